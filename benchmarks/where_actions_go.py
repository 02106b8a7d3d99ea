"""Where a policy's actions go in the episodes it completes: grasps that held, grasps that failed by the
success probability Phi_1 gave them, shifts by who chose them (the grid, the near shift in place of an
unlikely grasp, the sampled search when stuck) and refused actions. Action efficiency counts every one
of them, so this says which kind an extra point of it must come from.

    OPENBLAS_NUM_THREADS=1 python benchmarks/where_actions_go.py --scene unseen --seed 7000 --episodes 50 \
        --decisions networks --out runs/where_actions_go.json
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

from cli.arguments import add_decision_arguments, decision_overrides
from picking import atomic
from picking.action_space import Primitive
from picking.policies.hybrid_sac.policy import NEAR_SHIFT_WHY

P1_BINS = (0.25, 0.6)  # Phi_1's success probability: below the grasp floor, between, likely


def kind(action, info: dict, p1: float | None) -> str:
    """One executed (or refused) action's kind."""
    if not info["feasible"]:
        return f"{action.primitive.name.lower()} refused"
    if action.primitive == Primitive.GRASP:
        if info["success"]:
            return "grasp held"
        low, high = P1_BINS
        return "grasp failed, " + (f"p1 < {low}" if p1 < low else f"p1 {low}-{high}" if p1 < high else f"p1 >= {high}")
    chooser = "near shift" if action.why.startswith(NEAR_SHIFT_WHY) else action.source
    return f"shift ({chooser})" + ("" if info["effective"] else ", moved nothing")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default="default")
    p.add_argument("--scene", default="unseen")
    p.add_argument("--seed", type=int, default=7000)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--out", type=Path)
    add_decision_arguments(p)
    args = p.parse_args()

    from picking.env import PickingEnv
    from picking.policies import make_policy

    env = PickingEnv(args.scene, mode="train")
    policy = make_policy(args.policy, env, seed=0, warm_up=True, decisions=args.decisions,
                         overrides=decision_overrides(args.policy_set))
    agent, last = policy.agent, policy.agent.horizon - 1
    completed, other = Counter(), Counter()
    for seed in range(args.seed, args.seed + args.episodes):
        obs, _ = env.reset(seed)
        policy.reset(seed)
        kinds, done = [], False
        while not done:
            action = policy.act(obs, step=env.tally.actions)
            p1 = None
            if action.primitive == Primitive.GRASP:
                embedding = agent.embedding(obs.heightmap, Primitive.GRASP, last)
                p1 = float(agent.critic_values(embedding, Primitive.GRASP, last, np.array([[action.row, action.col]]),
                                               action.params[None], bf16=False)[0])
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            kinds.append(kind(action, info, p1))
        (completed if env.tally.terminated else other).update(kinds)
    result = {"policy": args.policy, "scene": args.scene, "seeds": [args.seed, args.seed + args.episodes - 1],
              "decisions": args.decisions, "policy_overrides": decision_overrides(args.policy_set),
              "completed_episodes": dict(completed.most_common()), "other_episodes": dict(other.most_common())}
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        atomic.write_text(args.out, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
