"""Wall time of whole decisions in the cell (network, batch checks, exact checks): ``policy.act`` timed
over seeded episodes of a scene, with the env stepping between decisions. Also counts the exact checks
each decision makes, how often the first candidate given to the exact check passes it, and how many
decisions saw the heightmap of the decision before unchanged (the env refused that action; the policy keeps
its networks' outputs there).

    .venv/bin/python benchmarks/bench_decisions.py --policy models/policies/default.pt --episodes 4 [--decisions networks]

``PICKING_REACHABILITY=off`` in the environment gives the same without the reachability map. On a CPU
with bf16 kernels the networks' passes run on a bf16 copy of the weights (the critic search stays fp32);
``PICKING_BF16=off`` times them in fp32 there too, and the JSON's ``bf16`` says which ran.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from cli.arguments import add_decision_arguments, decision_overrides
from picking import atomic
from picking.env import PickingEnv
from picking.policies import make_policy


def add_episode_arguments(p: argparse.ArgumentParser) -> None:
    """The policy file, how it decides, and the seeded episodes of a scene it decides in."""
    p.add_argument("--policy", default="models/policies/default.pt")
    p.add_argument("--scene", default="scenes/random.yaml")
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--seed", type=int, default=1000)
    add_decision_arguments(p)


def env_and_policy(args) -> tuple[PickingEnv, object]:
    """The env of ``--scene`` and the policy of ``--policy`` deciding as ``--decisions`` / ``--set`` say,
    warmed up as a controller starts."""
    env = PickingEnv(args.scene, mode="train")
    return env, make_policy(args.policy, env, seed=args.seed, warm_up=True, decisions=args.decisions,
                            overrides=decision_overrides(args.policy_set))


def play(env, policy, args, decide) -> None:
    """The ``--episodes`` seeded episodes from ``--seed``, each action ``decide(observation)``."""
    for seed in range(args.seed, args.seed + args.episodes):
        obs, _ = env.reset(seed)
        policy.reset(seed)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(decide(obs))
            done = terminated or truncated


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_episode_arguments(p)
    p.add_argument("--threads", type=int, default=2, help="torch threads")
    p.add_argument("--out", help="also write the JSON here")
    args = p.parse_args()
    overrides = decision_overrides(args.policy_set)
    torch.set_num_threads(args.threads)
    env, policy = env_and_policy(args)
    agent = getattr(policy, "agent", None)  # the hybrid SAC policy's networks; the heuristic has none
    checks: list[bool] = []  # exact-check answers within the decision being timed
    deciding = [False]

    def listener(kind, **kw):
        if kind == "exact" and deciding[0]:
            checks.append(bool(kw["result"].feasible))

    env.validator.listeners.append(listener)
    reachability = getattr(env.validator, "reachability", None)  # loaded, or built, before the clock runs
    times, per_decision, first_ok, unchanged = [], [], [], []
    last = [None]  # the heightmap of the decision before

    def timed(obs):
        unchanged.append(last[0] is not None and np.array_equal(last[0], obs.heightmap))  # the env refused
        last[0] = np.array(obs.heightmap, copy=True)
        checks.clear()
        deciding[0] = True
        start = time.perf_counter()
        action = policy.act(obs)
        times.append(time.perf_counter() - start)
        deciding[0] = False
        per_decision.append(len(checks))
        first_ok.append(bool(checks) and checks[0])
        return action

    play(env, policy, args, timed)
    t = np.array(times)
    result = {"policy": args.policy, "scene": args.scene, "seeds": [args.seed, args.seed + args.episodes - 1],
              "decision_rules": args.decisions, "policy_overrides": overrides, "threads": args.threads,
              "bf16": bool(getattr(agent, "use_bf16", False)),
              "reachability_map": reachability is not None, "decisions": len(t), "min_s": float(t.min()),
              "median_s": float(np.median(t)),
              "p90_s": float(np.percentile(t, 90)), "max_s": float(t.max()),
              "exact_checks_per_decision": float(np.mean(per_decision)),
              "first_exact_check_accepted": float(np.mean(first_ok)),
              "unchanged_heightmap_decisions": int(np.sum(unchanged)),
              "unchanged_heightmap_median_s": float(np.median(t[unchanged])) if any(unchanged) else None,
              "times_s": [round(float(x), 4) for x in t]}
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        atomic.write_text(args.out, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
