"""The stuck search's draws at the states where it runs: how many pass the batch check, the reachability map
and the exact check, per ``stuck_draws`` mode, on the same states.

The policy plays seeded episodes (networks only, as `picking-cli eval --decisions networks`); every state at
which its sampled search runs (nothing on the objects passed the critic search) is kept once. At each kept
state, per mode and primitive, ``--draws`` parameter sets at uniformly drawn object pixels (the grown mask, as
the search draws them) go through the batch check, then the reachability map, and up to ``--exact`` of those
it passes, in random order, through the exact check.

    python benchmarks/stuck_draws.py --scene scenes/close_to_wall.yaml --seed 7000 --episodes 15 \\
        --modes uniform,leaning --out docs/results/stuck_draws/close_to_wall.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.bench_decisions import play  # noqa: E402  (after the repo is on the path)
from picking import action_space as A  # noqa: E402
from picking import atomic  # noqa: E402
from picking.action_space import Primitive  # noqa: E402
from picking.env import PickingEnv  # noqa: E402
from picking.policies import make_policy  # noqa: E402
from picking.policies.hybrid_sac import policy as hybrid_policy  # noqa: E402
from picking.policies.hybrid_sac.search import leaning_draws  # noqa: E402
from picking.primitives import Action  # noqa: E402


def stuck_states(env, policy, args) -> list[tuple[np.ndarray, np.ndarray]]:
    """(heightmap, preferred pixels) of every distinct state at which the policy's sampled search ran, in the
    ``--episodes`` seeded episodes from ``--seed``."""
    states, seen = [], set()
    search = hybrid_policy.HybridSACPolicy._stuck_round

    def keep(self, observation, t, preferred, maps, grasp_only):
        key = observation.heightmap.tobytes()
        if key not in seen and preferred is not None and preferred.any():
            seen.add(key)
            states.append((observation.heightmap.copy(), preferred.copy()))
        return search(self, observation, t, preferred, maps, grasp_only)

    hybrid_policy.HybridSACPolicy._stuck_round = keep
    try:
        play(env, policy, args, lambda obs: policy.act(obs, step=env.tally.actions))
    finally:
        hybrid_policy.HybridSACPolicy._stuck_round = search
    return states


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default="default")
    p.add_argument("--scene", default="scenes/close_to_wall.yaml")
    p.add_argument("--seed", type=int, default=7000, help="first episode seed (held-out seeds: 7000 on)")
    p.add_argument("--episodes", type=int, default=15)
    p.add_argument("--modes", default="uniform,leaning", help="comma-separated: uniform, leaning")
    p.add_argument("--draws", type=int, default=4000, help="per primitive and state (stuck_samples)")
    p.add_argument("--exact", type=int, default=10, help="exact checks per primitive, state and mode")
    p.add_argument("--out")
    args = p.parse_args()
    modes = args.modes.split(",")
    for mode in modes:
        if mode not in ("uniform", "leaning"):
            p.error(f"--modes: {mode!r} is not one of uniform, leaning")
    env = PickingEnv(args.scene, mode="train")
    policy = make_policy(args.policy, env, seed=args.seed, warm_up=True, decisions="networks")
    states = stuck_states(env, policy, args)
    validator, rng = env.validator, np.random.default_rng(0)
    totals = {f"{p.name.lower()}_{mode}": dict.fromkeys(("batch", "reachable", "exact_checked", "exact", "states_with_batch",
                                                       "states_with_exact"), 0) for p in Primitive for mode in modes}
    for heightmap, preferred in states:
        pixels = np.argwhere(preferred)
        for primitive in Primitive:
            where = pixels[rng.integers(len(pixels), size=args.draws)]
            uniform = rng.uniform(-1.0, 1.0, size=(args.draws, A.ACTION_DIMS[primitive]))
            for mode in modes:  # the same pixels and uniform draws in every mode
                params = leaning_draws(primitive, where, uniform, rng) if mode == "leaning" else uniform
                ok = validator.batch_feasible(primitive, params, heightmap, where)
                reachable = np.zeros(len(ok), bool)
                if ok.any():
                    reachable[ok] = validator.reachable(primitive, params[ok], heightmap, where[ok])
                order = rng.permutation(np.flatnonzero(reachable))[:args.exact]
                exact = sum(validator.check(Action(primitive, int(where[i, 0]), int(where[i, 1]), params[i]),
                                            heightmap).feasible for i in order)
                t = totals[f"{primitive.name.lower()}_{mode}"]
                t["batch"] += int(ok.sum())
                t["reachable"] += int(reachable.sum())
                t["exact_checked"] += len(order)
                t["exact"] += int(exact)
                t["states_with_batch"] += int(ok.any())
                t["states_with_exact"] += int(exact > 0)
    result = {"policy": args.policy, "scene": args.scene, "seeds": [args.seed, args.seed + args.episodes - 1],
              "draws": args.draws, "exact_per_state": args.exact, "stuck_states": len(states), "totals": totals}
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        atomic.write_text(args.out, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
