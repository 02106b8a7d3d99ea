"""How well each step network's grasp critic separates the successful from the failed grasps of a replay
memory: ROC AUC of Q at the stored pixel and parameters against the reward (0.5 = no information).

In-sample (the memory the policy was trained on), so it is an upper bound on what the critic knows.

    .venv/bin/python benchmarks/critic_auc.py --replay runs/hybrid/replay.npz --policy models/policies/default.pt
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from picking.action_space import ACTION_DIMS, Primitive
from picking.policies.hybrid_sac.algorithm import load_policy
from picking.policies.hybrid_sac.replay import ReplayMemory


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Probability that a random positive scores above a random negative (ties count half)."""
    pos, neg = scores[labels], scores[~labels]
    if not len(pos) or not len(neg):
        return float("nan")
    greater = (pos[:, None] > neg[None, :]).mean()
    ties = (pos[:, None] == neg[None, :]).mean()
    return float(greater + 0.5 * ties)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--replay", default="runs/hybrid/replay.npz")
    p.add_argument("--policy", default="models/policies/default.pt")
    p.add_argument("--batch", type=int, default=32)
    args = p.parse_args()
    torch.set_num_threads(1)
    memory = ReplayMemory.load(args.replay)
    agent = load_policy(args.policy)
    n = len(memory)
    grasps = np.flatnonzero(memory.primitive[:n] == int(Primitive.GRASP))
    labels = memory.reward[grasps] > 0.5
    dims = ACTION_DIMS[Primitive.GRASP]
    out = {"transitions": n, "grasps": int(len(grasps)), "grasp_success": float(labels.mean())}
    for t in range(agent.horizon):
        values = []
        for start in range(0, len(grasps), args.batch):
            idx = grasps[start:start + args.batch]
            heightmaps = np.concatenate([memory.rgb[idx].astype(np.float32) / 255.0,
                                         memory.height[idx].astype(np.float32)[:, None]], axis=1)
            maps = agent.predict_maps(heightmaps, t=t, keep_embedding=True)
            embedding = maps[Primitive.GRASP]["embedding"]
            for j, i in enumerate(idx):
                q = agent.critic_values(embedding[j:j + 1], Primitive.GRASP, t, memory.pixel[i][None],
                                        memory.params[i][None, :dims])
                values.append(float(q[0]))
        values = np.array(values)
        out[f"phi_{t}"] = {"auc": roc_auc(values, labels), "mean_q_success": float(values[labels].mean()),
                           "mean_q_failure": float(values[~labels].mean())}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
