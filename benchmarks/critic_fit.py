"""Can the grasp critic learn yaw from a replay memory, and how fast? An offline, supervised diagnostic.

Fits a fresh grasp FCN's critic (the paper's architecture, BCE as Phi_1, Adam 1e-4, batch 16 balanced
grasps, rotation augmentation, bf16 autocast where the CPU has it) to the grasps of a replay memory, the
episodes split into train / held out, and reports on the held-out grasps every ``--eval-every`` updates:
ROC AUC of Q against success, and the share of elongated-object states whose best yaw (as in
``critic_auc.py``) closes the fingers across the object (chance 0.22).

Variants of the critic's action input (``--variants``, each a HybridSACConfig setting):

* ``paper``: the paper's normalized (pitch, yaw, width), concatenated with the pixel's features.
  Yaw wraps at +-90 degrees (the hand is symmetric), where the pitch changes sign.
* ``periodic``: ``action_encoding="periodic"``: (cos 2 yaw, sin 2 yaw, sin pitch cos yaw, sin pitch sin
  yaw, width), continuous across the wrap; concatenated.
* ``product``: periodic and ``critic_fusion="product"``: the action's features multiply the pixel's.
* ``ours``: product, and ``orientation_features`` (not steered): the embedding also carries the height's local
  orientation (structure tensor, doubled angle), the form the periodic yaw code has.
* ``steered``: ours, and ``steered_critic``: the critic also reads the embedding at 27 points laid out
  in the gripper's frame (turned by the yaw) around the pixel, where the fingers land.
* ``steered_wide``: steered with 16 sampled channels and 9 x 5 points (+-2 cm along the hand).
* ``rotated``: rotation-aware (VPG, Berscheid): the heightmap is turned by -yaw about the grid centre
  before the encoder, so every grasp closes along the same image axis and yaw leaves the action input
  (it is 0 there); scoring 16 yaws costs 16 encoder passes instead of one.

Held-out figures are computed in fp32 (training in bf16 autocast where the CPU has it). Not the training
command: it trains nothing that is shipped. On the fixed dataset of ``picking-cli collect`` (what the
README reports):

    picking-cli collect --out runs/dataset --steps 4000 --workers 2
    python benchmarks/critic_fit.py --replay runs/dataset/replay.npz --updates 1500 --eval-every 250 \\
        --variants paper,product,ours,steered,steered_wide,rotated

``--extra-replay`` adds a second dataset (``picking-cli collect --seed 1``) to the training split only.

``--policy FILE`` fits nothing: it scores the held-out grasps with a trained policy's grasp critics (each
step network's, Phi_0 and Phi_{H-1}) the same way, so the critic the training shipped is measured on the
same held-out grasps as the offline fits (its training never saw these episodes):

    python benchmarks/critic_fit.py --replay runs/dataset/replay.npz --policy models/policies/default.pt
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F
from critic_auc import ALIGNED_DEG, long_axis, roc_auc, yaw_error_deg, yaw_sweep

from picking import action_space as A
from picking import atomic
from picking.action_space import Primitive
from picking.policies.hybrid_sac.configuration import HybridSACConfig, network_size
from picking.policies.hybrid_sac.model import FCN
from picking.policies.hybrid_sac.processing import augment_batch
from picking.policies.hybrid_sac.replay import ReplayMemory
from picking.policies.numerics import bf16_supported

VARIANTS = {
    "paper": {"action_encoding": "normalized", "critic_fusion": "concat", "orientation_features": False,
              "steered_critic": False},
    "periodic": {"action_encoding": "periodic", "critic_fusion": "concat", "orientation_features": False,
                 "steered_critic": False},
    "product": {"action_encoding": "periodic", "critic_fusion": "product", "orientation_features": False,
                "steered_critic": False},
    "ours": {"action_encoding": "periodic", "critic_fusion": "product", "orientation_features": True,
             "steered_critic": False},
    "steered": {"action_encoding": "periodic", "critic_fusion": "product", "orientation_features": True,
                "steered_critic": True},
    "steered_wide": {"action_encoding": "periodic", "critic_fusion": "product", "orientation_features": True,
                     "steered_critic": True, "steered_channels": 16, "steered_reach": 4},
    "rotated": {"action_encoding": "normalized", "critic_fusion": "concat", "orientation_features": False,
                "steered_critic": False},
}


def rotated_scores(fcn: FCN, heightmaps: torch.Tensor, pixels: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
    """Rotation-aware raw critic (N,): each heightmap turned by -yaw of its grasp, the grasp's yaw then 0.
    A pixel that leaves the grid under the turn scores -inf."""
    yaw = torch.as_tensor(A.denormalize(Primitive.GRASP, params[:, :3].numpy())[:, 1])
    batch = augment_batch({"heightmap": heightmaps, "next_heightmap": heightmaps, "pixel": pixels.long(),
                           "params": params[:, :3].float(), "primitive": torch.zeros(len(params), dtype=torch.long)},
                          theta=-yaw)
    kept = (batch["rotation"] != 0) | (yaw == 0)
    embedding = fcn.embed(batch["heightmap"].contiguous(memory_format=torch.channels_last))
    raw = fcn.query(embedding, batch["pixel"], batch["params"]).float()
    return raw.masked_fill(~kept, -math.inf)


def split_episodes(memory: ReplayMemory, held_out: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Grasp indices of the train and held-out episodes (an episode ends at a ``done`` transition)."""
    n = len(memory)
    if (memory.episode[:n] >= 0).all():  # collected datasets store their episodes
        episode = memory.episode[:n]
    else:  # a training memory: episodes end at a ``done`` transition (truncated ones merge with the next)
        if n == memory.capacity and memory.ptr != 0:
            raise SystemExit("the replay memory has wrapped around: its slots are no longer in episode order")
        episode = np.concatenate([[0], np.cumsum(memory.done[: n - 1])])
    episodes = np.unique(episode)
    rng = np.random.default_rng(seed)
    test_episodes = rng.choice(episodes, int(round(held_out * len(episodes))), replace=False)
    grasps = np.flatnonzero(memory.primitive[:n] == int(Primitive.GRASP))
    test = np.isin(episode[grasps], test_episodes)
    return grasps[~test], grasps[test]


@torch.no_grad()
def evaluate(fcn: FCN, memory: ReplayMemory, idx: np.ndarray, axes: dict, yaws: np.ndarray,
             rotated: bool = False) -> dict[str, float]:
    """Held-out AUC and yaw alignment, in fp32."""
    fcn.eval()
    scores, errors = [], []
    for start in range(0, len(idx), 32):
        chunk = idx[start:start + 32]
        maps = torch.as_tensor(memory.heightmaps(chunk))
        pixels = torch.as_tensor(memory.pixel[chunk])
        if rotated:  # the heightmap turned per grasp: one encoder pass per scored yaw
            def critic(j: slice, where: torch.Tensor, params: torch.Tensor, maps=maps) -> torch.Tensor:
                n = len(params)
                return rotated_scores(fcn, maps[j].expand(n, -1, -1, -1).contiguous(), where.reshape(n, 2), params)
        else:  # one encoder pass per state, the critic head per scored yaw
            embedding = fcn.embed(maps.contiguous(memory_format=torch.channels_last))

            def critic(j: slice, where: torch.Tensor, params: torch.Tensor, embedding=embedding) -> torch.Tensor:
                return fcn.query(embedding[j], where.reshape(embedding[j].shape[0], -1, 2), params).float()
        scores += critic(slice(None), pixels, torch.as_tensor(memory.params[chunk, :3])).tolist()
        for j, i in enumerate(chunk):
            axis = axes.get(int(i))
            if axis is None:
                continue
            width = float(A.denormalize(Primitive.GRASP, memory.params[i, :3])[2])
            sweep = torch.as_tensor(yaw_sweep(width, yaws), dtype=torch.float32)
            q = critic(slice(j, j + 1), pixels[j:j + 1].expand(len(yaws), -1), sweep)
            errors.append(float(yaw_error_deg(yaws[int(torch.argmax(q))], axis)))
    fcn.train()
    labels = memory.reward[idx] > 0.5
    errors = np.array(errors)
    return {"auc": roc_auc(np.array(scores), labels), "best_yaw_aligned": float((errors < ALIGNED_DEG).mean()),
            "best_yaw_median_error_deg": float(np.median(errors))}


def variant_settings(name: str) -> dict:
    """A variant's HybridSACConfig settings; ``NAME@WxH`` is NAME with encoder_width W and head_channels H
    (the network's size; the paper's is 64x256)."""
    base, _, size = name.partition("@")
    if base not in VARIANTS:
        raise ValueError(f"{base!r} is not one of {sorted(VARIANTS)}")
    return {**VARIANTS[base], **(network_size(size) if size else {})}


def fit(memory: ReplayMemory, train: np.ndarray, test: np.ndarray, axes: dict, variant: str, args) -> list[dict]:
    config = HybridSACConfig(seed=args.seed, **variant_settings(variant))
    rotated = variant.partition("@")[0] == "rotated"
    torch.manual_seed(args.seed)
    fcn = FCN(3, config, Primitive.GRASP).to(memory_format=torch.channels_last)
    params = list(fcn.encoder.parameters()) + list(fcn.state_bridge.parameters()) + \
        list(fcn.action_bridge.parameters()) + list(fcn.critic.parameters())
    optimizer = torch.optim.Adam(params, lr=args.lr if args.lr is not None else config.lr)
    use_bf16 = bf16_supported()
    autocast = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if use_bf16 else contextlib.nullcontext
    rng = np.random.default_rng(args.seed)
    generator = torch.Generator().manual_seed(args.seed)
    success, failure = train[memory.reward[train] > 0.5], train[memory.reward[train] <= 0.5]
    yaws = np.linspace(-np.pi / 2, np.pi / 2, args.yaws, endpoint=False)
    # Polyak average of the weights (--ema): the fit's held-out figures swing between evaluations, the
    # average's less; both are reported.
    averaged = (torch.optim.swa_utils.AveragedModel(fcn, multi_avg_fn=torch.optim.swa_utils.get_ema_multi_avg_fn(args.ema))
                if args.ema else None)
    history, start = [], time.perf_counter()
    for update in range(args.updates + 1):
        if update % args.eval_every == 0:
            row = {"variant": variant, "updates": update, "wall_s": round(time.perf_counter() - start, 1),
                   **evaluate(fcn, memory, test, axes, yaws, rotated=rotated)}
            if averaged is not None:
                row["ema"] = {"decay": args.ema, **evaluate(averaged.module, memory, test, axes, yaws,
                                                            rotated=rotated)}
            history.append(row)
            print(json.dumps(row), flush=True)
        if update == args.updates:
            break
        idx = np.concatenate([rng.choice(success, 8), rng.choice(failure, 8)])
        heightmap = torch.as_tensor(memory.heightmaps(idx))
        batch = {"heightmap": heightmap, "next_heightmap": heightmap,  # s_{t+1} is not used by a BCE critic
                 "pixel": torch.as_tensor(memory.pixel[idx]), "params": torch.as_tensor(memory.params[idx]),
                 "primitive": torch.as_tensor(memory.primitive[idx])}
        target = torch.as_tensor(memory.reward[idx], dtype=torch.float32)
        with autocast():
            if rotated:  # the turn by -yaw replaces the random rotation
                raw = rotated_scores(fcn, batch["heightmap"], batch["pixel"], batch["params"])
                kept = torch.isfinite(raw)
                raw, target = raw[kept], target[kept]
            else:
                batch = augment_batch(batch, generator, config.rotation_tries, config.rotation_interpolation)
                embedding = fcn.embed(batch["heightmap"].contiguous(memory_format=torch.channels_last))
                raw = fcn.query(embedding, batch["pixel"], batch["params"][:, :3]).float()
        loss = F.binary_cross_entropy_with_logits(raw, target)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if averaged is not None:
            averaged.update_parameters(fcn)
    return history


def trained_critics(path: str, memory: ReplayMemory, test: np.ndarray, axes: dict, args) -> list[dict]:
    """Held-out figures of a policy file's grasp critics, one row per step network."""
    from picking.policies.hybrid_sac.files import load_policy

    agent = load_policy(path, use_bf16=False)
    yaws = np.linspace(-np.pi / 2, np.pi / 2, args.yaws, endpoint=False)
    rows = []
    for t in range(agent.config.horizon):
        fcn = agent.networks.fcn(t, Primitive.GRASP)
        row = {"policy": path, "step_network": t, **evaluate(fcn, memory, test, axes, yaws)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--replay", default="runs/hybrid/replay.npz",
                   help="replay memory file(s) of the dataset; comma-separated files are concatenated first")
    p.add_argument("--updates", type=int, default=1500)
    p.add_argument("--eval-every", type=int, default=250)
    p.add_argument("--variants", default="paper,ours",
                   help=f"comma-separated from {sorted(VARIANTS)}, each optionally @WIDTHxHEADS (e.g. ours@32x128)")
    p.add_argument("--lr", type=float, default=None, help="Adam learning rate (default: HybridSACConfig.lr, 1e-4)")
    p.add_argument("--held-out", type=float, default=0.25, help="share of episodes held out")
    p.add_argument("--yaws", type=int, default=16)
    p.add_argument("--elongation", type=float, default=1.6)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--first", type=int, default=None,
                   help="use only the memory's first N transitions: the memory as it was at env step N (until it wraps)")
    p.add_argument("--extra-replay", default=None,
                   help="another dataset's replay memory whose grasps all join the training split (the held-out "
                        "grasps stay those of --replay, so figures compare with a fit on --replay alone)")
    p.add_argument("--out", default=None, help="JSON file for the history")
    p.add_argument("--ema", type=float, default=None,
                   help="also score an exponential moving average of the fitted weights with this decay (0.99: "
                        "about the last 100 updates)")
    p.add_argument("--policy", default=None,
                   help="fit nothing: score the held-out grasps with this policy file's grasp critics")
    args = p.parse_args()
    if args.ema is not None and not 0.0 < args.ema < 1.0:
        p.error(f"--ema: {args.ema} is outside (0, 1)")
    variants = [e.strip() for e in args.variants.split(",") if e.strip()]
    for e in variants:
        try:
            variant_settings(e)
        except ValueError as error:
            p.error(f"--variants: {error}")
    torch.set_num_threads(args.threads)
    try:
        # several files (comma-separated, e.g. the chunks of one collection) are one dataset
        memories = [ReplayMemory.load(f.strip()) for f in args.replay.split(",") if f.strip()]
        memory = memories[0] if len(memories) == 1 else ReplayMemory.concatenate(memories)
        extra = ReplayMemory.load(args.extra_replay) if args.extra_replay else None
    except ValueError as e:  # missing, truncated or not a replay memory: one line, no traceback
        print(f"critic_fit: {e}", file=sys.stderr)
        return 2
    if args.first is not None:
        if not 1 <= args.first <= len(memory):
            p.error(f"--first: {args.first} is outside 1..{len(memory)}, the transitions in {args.replay}")
        memory.size = args.first  # slots fill in order, so the first N are the memory at step N
    train, test = split_episodes(memory, args.held_out, args.seed)
    if args.extra_replay:
        n = len(memory)
        memory = ReplayMemory.concatenate([memory, extra])
        train = np.concatenate([train, n + np.flatnonzero(memory.primitive[n:len(memory)] == int(Primitive.GRASP))])
    axes = {int(i): a for i in test
            if (a := long_axis(memory.height[i].astype(np.float32), memory.pixel[i], args.elongation)) is not None}
    print(json.dumps({"train_grasps": int(len(train)), "held_out_grasps": int(len(test)),
                      "held_out_elongated": len(axes),
                      "held_out_success": float((memory.reward[test] > 0.5).mean())}), flush=True)
    if args.policy:
        history = trained_critics(args.policy, memory, test, axes, args)
    else:
        history = [row for e in variants for row in fit(memory, train, test, axes, e, args)]
    if args.out:
        atomic.write_text(args.out, json.dumps(history, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
