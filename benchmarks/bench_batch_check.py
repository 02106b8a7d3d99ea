"""The batch check's two forms on the calls of real decisions: every COARSE_STEP-th point first, then the rest
for the candidates left clear (``picking.validation``, the default), against one pass over all the points.
Records the batch checks that a policy's decisions make over seeded episodes, replays each call in both forms
in turn (A B A B ..., so a drift of the machine's speed falls on both) and prints the time per decision of
each, their ratio and whether every answer was the same.

    python benchmarks/bench_batch_check.py --policy models/policies/default.pt --episodes 4 [--scene ...]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from bench_decisions import add_episode_arguments, env_and_policy, play  # its sibling in benchmarks/

from picking import validation


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_episode_arguments(p)
    p.add_argument("--repeats", type=int, default=3, help="replays of every call in each form")
    args = p.parse_args()
    torch.set_num_threads(1)
    env, policy = env_and_policy(args)
    validator, calls, actions = env.validator, [], []
    check = validator.batch_feasible

    def recording(primitive, params, heightmap, pixels=None):
        calls.append((primitive, np.array(params), np.array(heightmap), None if pixels is None else np.array(pixels)))
        return check(primitive, params, heightmap, pixels)

    def act(obs):
        actions.append(policy.act(obs))
        return actions[-1]

    validator.batch_feasible = recording
    play(env, policy, args, act)
    validator.batch_feasible = check
    decisions = len(actions)
    seconds, same = {"coarse": 0.0, "one_pass": 0.0}, True
    threshold = validation.COARSE_MIN_CANDIDATES
    for _ in range(args.repeats):
        for call in calls:
            answers = []
            for form, minimum in (("coarse", threshold), ("one_pass", 10**12)):
                validation.COARSE_MIN_CANDIDATES = minimum
                start = time.perf_counter()
                answers.append(check(*call))
                seconds[form] += time.perf_counter() - start
            same &= bool(np.array_equal(*answers))
    validation.COARSE_MIN_CANDIDATES = threshold
    per_decision = {k: 1e3 * v / args.repeats / decisions for k, v in seconds.items()}
    print(json.dumps({"policy": args.policy, "scene": args.scene, "decision_rules": args.decisions,
                      "seeds": [args.seed, args.seed + args.episodes - 1], "decisions": decisions,
                      "batch_checks": len(calls), "ms_per_decision": per_decision,
                      "coarse_over_one_pass": seconds["coarse"] / seconds["one_pass"], "same_answers": same},
                     indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
