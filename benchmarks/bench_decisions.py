"""Wall time of whole decisions in the cell (network, batch checks, exact checks): ``policy.act`` timed
over seeded episodes of a scene, with the env stepping between decisions.

    .venv/bin/python benchmarks/bench_decisions.py --policy models/policies/default.pt --episodes 2
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from picking.env import PickingEnv
from picking.policies import make_policy


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default="models/policies/default.pt")
    p.add_argument("--scene", default="scenes/random.yaml")
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--seed", type=int, default=1000)
    args = p.parse_args()
    env = PickingEnv(args.scene, mode="train")
    policy = make_policy(args.policy, env, seed=args.seed)
    times = []
    for seed in range(args.seed, args.seed + args.episodes):
        obs, _ = env.reset(seed)
        policy.reset(seed)
        done = False
        while not done:
            start = time.perf_counter()
            action = policy.act(obs)
            times.append(time.perf_counter() - start)
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    t = np.array(times)
    print(json.dumps({"decisions": len(t), "min_s": float(t.min()), "median_s": float(np.median(t)),
                      "p90_s": float(np.percentile(t, 90)), "max_s": float(t.max())}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
