"""What Phi_0's bootstrap target tells its shift critic: an offline diagnostic on stored transitions.

For transitions of a replay memory (e.g. the one command's demonstrations), at shifts and grasps near a
wall (the pixel within ``--wall-cells`` of the map's edge) and inside: Phi_0's value of the stored action
(fp32) against its training target ``y_0 = r + gamma (1 - done) max Q_1(s')`` as the learner computes it
(``HybridSAC.max_next_q``: Phi_1 at the bootstrap pixels of s', prior-corrected). Reports the means, the
target's spread and the correlation. A target with almost no spread cannot teach the critic which shifts
help. Trains nothing.

    python benchmarks/phi0_targets.py --policy models/policies/default.pt \\
        --replay runs/final/demonstrations/replay.npz --out docs/results/learner/phi0_targets_default.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default="models/policies/default.pt")
    p.add_argument("--replay", required=True, help="a replay memory .npz (picking-cli collect, or a run's)")
    p.add_argument("--states", type=int, default=192, help="transitions per primitive and place")
    p.add_argument("--wall-cells", type=int, default=8, help="cells from the map's edge that count as a wall")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", default=None)
    args = p.parse_args()

    import torch

    from picking import atomic
    from picking.action_space import ACTION_DIMS, Primitive
    from picking.policies.hybrid_sac.files import load_policy
    from picking.policies.hybrid_sac.replay import ReplayMemory

    torch.set_num_threads(args.threads)
    agent = load_policy(args.policy, use_bf16=False)
    memory = ReplayMemory.load(args.replay)
    n, (h, w) = len(memory), memory.shape
    rng = np.random.default_rng(args.seed)
    prior = memory.grasp_success_rate() or float("nan")
    rows, cols = memory.pixel[:n, 0], memory.pixel[:n, 1]
    wall = np.minimum.reduce([rows, h - 1 - rows, cols, w - 1 - cols]) <= args.wall_cells
    out = {"policy": args.policy, "replay": args.replay, "transitions": n, "wall_cells": args.wall_cells,
           "seed": args.seed, "groups": {}}
    for primitive in (Primitive.SHIFT, Primitive.GRASP):
        for place, where in (("wall", wall), ("inside", ~wall)):
            pool = np.nonzero((memory.primitive[:n] == int(primitive)) & where)[0]
            chosen = rng.choice(pool, min(args.states, len(pool)), replace=False)
            values, targets = [], []
            for part in np.array_split(chosen, max(1, len(chosen) // 16)):
                batch = memory.batch(part)
                reward, done = (torch.as_tensor(batch[k], dtype=torch.float32) for k in ("reward", "done"))
                mask = None if batch.get("next_mask") is None else torch.as_tensor(batch["next_mask"], dtype=torch.bool)
                target = reward + agent.config.gamma * (1.0 - done) * agent.max_next_q(
                    batch["next_heightmap"], 1, mask, prior)
                targets += target.tolist()
                for i, j in enumerate(part):
                    embedding = agent.embedding(batch["heightmap"][i:i + 1], primitive, 0, bf16=False)
                    params = memory.params[j][None, :ACTION_DIMS[primitive]]
                    values.append(float(agent.critic_values(embedding, primitive, 0, memory.pixel[j][None], params,
                                                            bf16=False)[0]))
            v, y = np.array(values), np.array(targets)
            group = {"stored": int(len(pool)), "states": int(len(chosen)), "phi0_mean": float(v.mean()),
                     "target_mean": float(y.mean()), "target_sd": float(y.std()),
                     "correlation": float(np.corrcoef(v, y)[0, 1]), "rmse": float(np.sqrt(((v - y) ** 2).mean()))}
            out["groups"][f"{primitive.name.lower()}_{place}"] = group
            print(f"{primitive.name.lower():5s} {place:6s} {len(chosen)} of {len(pool)}: Phi_0 {group['phi0_mean']:.3f}, "
                  f"target {group['target_mean']:.3f} (sd {group['target_sd']:.3f}), "
                  f"correlation {group['correlation']:.2f}", flush=True)
    if args.out:
        atomic.write_text(Path(args.out), json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
