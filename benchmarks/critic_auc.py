"""What each step network's grasp critic (and actor) knows about the grasps of a replay memory.

* ROC AUC of Q at the stored pixel and parameters against the reward (0.5 = no information).
* Yaw: for grasps on elongated objects (an object region of the heightmap, found by height, whose long
  axis is at least ``--elongation`` times its short one), does the critic prefer the yaw that closes the
  fingers across the object? At the stored pixel, width and pitch 0, Q is evaluated over ``--yaws``
  evenly spaced yaws; the share of states whose best yaw lies within 20 degrees of the long axis is
  compared with chance (40 / 180 = 0.22). The actor's own yaw at that pixel gets the same measure, and
  the memory's success rate of grasps within / beyond 20 degrees says how much yaw matters.

In-sample (the memory the policy was trained on), so it is an upper bound on what the critic knows.

    .venv/bin/python benchmarks/critic_auc.py --replay runs/hybrid/replay.npz --policy models/policies/default.pt
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from picking import action_space as A
from picking.action_space import ACTION_DIMS, Primitive
from picking.perception import MASK_HEIGHT_THRESHOLD
from picking.policies.heuristic import object_regions, principal_axis
from picking.policies.hybrid_sac.files import load_policy
from picking.policies.hybrid_sac.replay import ReplayMemory

ALIGNED_DEG = 20.0  # a grasp yaw within this of the object's long axis closes the fingers across it


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Probability that a random positive scores above a random negative (ties count half)."""
    pos, neg = scores[labels], scores[~labels]
    if not len(pos) or not len(neg):
        return float("nan")
    greater = (pos[:, None] > neg[None, :]).mean()
    ties = (pos[:, None] == neg[None, :]).mean()
    return float(greater + 0.5 * ties)


def long_axis(height: np.ndarray, pixel: np.ndarray, elongation: float) -> float | None:
    """Long-axis angle (rad, about world z) of the elongated object region under ``pixel``, else None."""
    for region in object_regions(height > MASK_HEIGHT_THRESHOLD):
        if (region == pixel).all(axis=1).any():
            angle, major, minor = principal_axis(region)
            return angle if major >= elongation * minor else None
    return None


def yaw_error_deg(yaw: np.ndarray | float, axis: float) -> np.ndarray:
    """Angle (deg, 0-90) between grasp yaws and an axis; the hand is symmetric, so modulo 180 degrees."""
    return np.degrees(np.abs((np.asarray(yaw) - axis + np.pi / 2) % np.pi - np.pi / 2))


def yaw_sweep(width: float, yaws: np.ndarray) -> np.ndarray:
    """Normalized grasp parameters (len(yaws), 3): each yaw at pitch 0 and the given width (m)."""
    zeros = np.zeros(len(yaws))
    return A.normalize(Primitive.GRASP, np.stack([zeros, yaws, np.full(len(yaws), width)], axis=1))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--replay", default="runs/hybrid/replay.npz")
    p.add_argument("--policy", default="models/policies/default.pt")
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--yaws", type=int, default=16, help="yaws the critic is evaluated at per state")
    p.add_argument("--elongation", type=float, default=1.6, help="long / short axis of an elongated object")
    args = p.parse_args()
    torch.set_num_threads(1)
    memory = ReplayMemory.load(args.replay)
    agent = load_policy(args.policy)
    n = len(memory)
    grasps = np.flatnonzero(memory.primitive[:n] == int(Primitive.GRASP))
    labels = memory.reward[grasps] > 0.5
    dims = ACTION_DIMS[Primitive.GRASP]
    yaw_index = A.YAW_INDEX[Primitive.GRASP]
    axes = {int(i): long_axis(memory.height[i].astype(np.float32), memory.pixel[i], args.elongation) for i in grasps}
    elongated = np.array([i for i in grasps if axes[int(i)] is not None])
    stored = {int(i): A.denormalize(Primitive.GRASP, memory.params[i, :dims]) for i in elongated}  # physical
    aligned = np.array([yaw_error_deg(stored[int(i)][yaw_index], axes[int(i)]) < ALIGNED_DEG for i in elongated], bool)
    success = memory.reward[elongated] > 0.5
    out = {"transitions": n, "grasps": int(len(grasps)), "grasp_success": float(labels.mean()),
           "elongated_grasps": int(len(elongated)),
           "success_aligned": float(success[aligned].mean()) if aligned.any() else float("nan"),
           "success_misaligned": float(success[~aligned].mean()) if (~aligned).any() else float("nan"),
           "stored_aligned": float(aligned.mean()), "chance_aligned": 2 * ALIGNED_DEG / 180.0}
    yaws = np.linspace(-np.pi / 2, np.pi / 2, args.yaws, endpoint=False)
    for t in range(agent.horizon):
        values, critic_err, actor_err = [], [], []
        for start in range(0, len(grasps), args.batch):
            idx = grasps[start:start + args.batch]
            maps = agent.predict_maps(memory.heightmaps(idx), t=t, keep_embedding=True)
            embedding = maps[Primitive.GRASP]["embedding"]
            for j, i in enumerate(idx):
                q = agent.critic_values(embedding[j:j + 1], Primitive.GRASP, t, memory.pixel[i][None],
                                        memory.params[i][None, :dims])
                values.append(float(q[0]))
                axis = axes[int(i)]
                if axis is None:
                    continue
                sweep = yaw_sweep(stored[int(i)][2], yaws)
                q_yaw = agent.critic_values(embedding[j:j + 1], Primitive.GRASP, t,
                                            np.repeat(memory.pixel[i][None], len(yaws), 0), sweep)
                critic_err.append(float(yaw_error_deg(yaws[int(np.argmax(q_yaw))], axis)))
                r, c = memory.pixel[i]
                actor = A.denormalize(Primitive.GRASP, maps[Primitive.GRASP]["action"][j, :, r, c].numpy())
                actor_err.append(float(yaw_error_deg(actor[yaw_index], axis)))
        values, critic_err, actor_err = np.array(values), np.array(critic_err), np.array(actor_err)
        out[f"phi_{t}"] = {"auc": roc_auc(values, labels), "mean_q_success": float(values[labels].mean()),
                           "mean_q_failure": float(values[~labels].mean()),
                           "critic_best_yaw_aligned": float((critic_err < ALIGNED_DEG).mean()),
                           "critic_best_yaw_median_error_deg": float(np.median(critic_err)),
                           "actor_yaw_aligned": float((actor_err < ALIGNED_DEG).mean()),
                           "actor_yaw_median_error_deg": float(np.median(actor_err))}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
