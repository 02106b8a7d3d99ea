"""How many of the learner's exploratory actions can run? Plays a few seeded training episodes with the
learner exploring (no heuristic steps) and counts the actions that validation rejects in the env.

``before``: the code before validated exploration (feasibility masks for the actor's mean, the sampled
parameters never checked, ``validate_exploration=False``); ``after``: every sample through the batch and
exact checks first, the greedy search when none passes. The same policy file, seeds and scene for both.

    python benchmarks/exploration_rejections.py --policy models/policies/default.pt --seeds 12 --actions 6
"""

from __future__ import annotations

import argparse
import collections
import json
import time

import torch


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default="models/policies/default.pt")
    p.add_argument("--scene", default="train")
    p.add_argument("--seeds", type=int, default=12, help="episodes, seeds 0..N-1")
    p.add_argument("--actions", type=int, default=6, help="learner actions per episode at most")
    p.add_argument("--variants", default="before,after")
    args = p.parse_args()
    torch.set_num_threads(1)
    from picking.env import PickingEnv
    from picking.policies.hybrid_sac.files import load_policy
    from picking.policies.hybrid_sac.learner import HybridSACLearner

    env = PickingEnv(args.scene, mode="train")
    saved = load_policy(args.policy)
    out = {"policy": args.policy, "scene": args.scene, "seeds": args.seeds, "actions_per_episode": args.actions}
    for variant in [v.strip() for v in args.variants.split(",") if v.strip()]:
        if variant not in ("before", "after"):
            p.error(f"--variants: {variant!r} is not one of ['after', 'before']")
        config = type(saved.config).from_dict({**saved.config.to_dict(), "validate_exploration": variant == "after"})
        learner = HybridSACLearner(config, env.validator, seed=0)
        learner.agent.networks.load_state_dict(saved.networks.state_dict())
        counts = collections.Counter()
        reasons = collections.Counter()
        start = time.perf_counter()
        for seed in range(args.seeds):
            obs, _ = env.reset(seed)
            learner.reset_episode(seed)
            learner.agent.act_generator.manual_seed(seed)
            for step in range(args.actions):
                action = learner.act(obs, env_step=10**6, episode_step=step, explore=True)
                obs, _, terminated, truncated, info = env.step(action)
                name = action.primitive.name.lower()
                counts[f"{name}s"] += 1
                if not info["feasible"]:
                    counts[f"{name}s_rejected"] += 1
                    reasons[info["reason"].split(":")[0]] += 1
                if terminated or truncated:
                    break
        total = counts["grasps"] + counts["shifts"]
        rejected = counts["grasps_rejected"] + counts["shifts_rejected"]
        out[variant] = {**counts, "actions": total, "rejected": rejected,
                        "rejected_share": round(rejected / max(total, 1), 3), "reasons": dict(reasons),
                        "wall_s": round(time.perf_counter() - start, 1)}
        print(json.dumps({variant: out[variant]}), flush=True)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
