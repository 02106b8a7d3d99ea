"""Speed of the hybrid SAC policy on this machine; prints one JSON object.

ms per decision: ``HybridSAC.act`` on one 60x80 heightmap (both primitives' FCNs, full action and Q maps,
argmax), bf16 autocast + channels_last vs fp32. ms per update: ``HybridSAC.update`` on a batch of 16
(both step networks x both primitives, bootstrap targets, rotation augmentation, Adam), per precision.

    .venv/bin/python benchmarks/bench_policy.py [--threads 2] [--repeats 20] [--update-repeats 3]

``--variants`` times updates of learner variants on the same batches (A/B of the update's cost), in bf16 where
the CPU has it natively and fp32 otherwise (``--precision``):
``paper`` (configuration.PAPER), each of our cheaper choices alone on top of it, and ``ours`` (the defaults).

    .venv/bin/python benchmarks/bench_policy.py --threads 1 --repeats 3 --update-repeats 6 --skip-fp32-update \\
        --variants paper,detached,own_states,bootstrap,last_shift,ours

``--network`` measures instead the networks of one greedy decision (both primitives, batch 1, bf16 where the
CPU has it, as ``HybridSACPolicy`` runs them): the encoders with the heads at ``--pixels`` candidate pixels
only (the default decision; 760 is typical of the grown object mask at the start of a randomized episode),
the encoders alone, and the heads at all 4,800 pixels (the decision before), in ms (min, median) and GFLOP
per decision (counted with ``torch.utils.flop_counter`` on the fp32 path: convolutions and matmuls; the
bilinear sampling and elementwise ops are left out). Also this CPU's sustained bf16 GFLOP/s: a 2048^3
matmul, and the encoder at batch 16.

    .venv/bin/python benchmarks/bench_policy.py --network --threads 2 --repeats 20
"""

from __future__ import annotations

import argparse
import itertools
import json
import platform
import statistics
import time

import numpy as np
import torch

from picking.action_space import ACTION_DIMS, HEIGHTMAP_SHAPE, Primitive
from picking.policies.hybrid_sac import HybridSAC, HybridSACConfig, ReplayMemory, bf16_supported
from picking.policies.hybrid_sac.configuration import PAPER, network_size

# learner variants for the update A/B: the paper's choices, with one of ours switched on, or all of ours
VARIANTS = {
    "paper": dict(PAPER),
    "detached": {**PAPER, "actor_updates_encoder": False},  # actor head on detached encoder features
    "own_states": {**PAPER, "actor_updates_encoder": False, "own_states_only": True},  # ... on its own transitions only
    "bootstrap": {**PAPER, "bootstrap_pixels": 256},  # max Q_1(s') heads at 256 object pixels only
    "last_shift": {**PAPER, "train_last_shift": False},  # Phi_1's shift critic (fixed target 0) not trained
    "ours": {},
}


def _heightmap(rng: np.random.Generator) -> np.ndarray:
    hm = np.zeros((4, *HEIGHTMAP_SHAPE), np.float32)
    hm[:3] = 0.3
    for _ in range(int(rng.integers(1, 5))):
        r, c = int(rng.integers(0, 50)), int(rng.integers(0, 70))
        hm[:3, r : r + 8, c : c + 8] = rng.random((3, 1, 1))
        hm[3, r : r + 8, c : c + 8] = rng.uniform(0.02, 0.06)
    return hm


def _timed(fn, repeats: int, warmup: int) -> dict[str, float]:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return {"median_ms": round(statistics.median(times), 2), "min_ms": round(min(times), 2), "repeats": repeats}


def _flop_count(fn) -> float:
    """GFLOP of the convolutions and matmuls ``fn`` runs (FlopCounterMode: 2 per multiply-add)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops() / 1e9


def _decision_networks(agent: HybridSAC, heightmap: np.ndarray, pixels: np.ndarray) -> dict:
    """One decision's network passes, both primitives: sparse heads (today's), encoders alone, whole maps."""
    x = agent._heightmaps(heightmap)
    encoders = torch.no_grad()(lambda: agent.inference_networks().embeddings(x, 0))
    return {
        "sparse_heads": lambda: agent.predict_maps(heightmap, t=0, keep_embedding=True, pixels=pixels),
        "encoders_only": encoders,
        "whole_maps": lambda: agent.predict_maps(heightmap, t=0, keep_embedding=True),
    }


def _timed_together(fns: dict, repeats: int, warmup: int) -> dict[str, dict[str, float]]:
    """:func:`_timed` of each of ``fns``, run in turns so that each sees the same load of a shared CPU."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for i in range(warmup + repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            if i >= warmup:
                times[name].append((time.perf_counter() - t0) * 1e3)
    return {name: {"median_ms": round(statistics.median(t), 2), "min_ms": round(min(t), 2), "repeats": repeats}
            for name, t in times.items()}


def parse_sizes(text: str) -> list[dict[str, int]]:
    """``"64x256,32x128"`` -> network sizes (encoder_width, head_channels); the paper's is 64x256."""
    try:
        return [network_size(item) for item in text.split(",") if item.strip()]
    except ValueError as error:
        raise SystemExit(f"--sizes: {error}") from None


def size_name(size: dict[str, int]) -> str:
    return f"{size['encoder_width']}x{size['head_channels']}"


def network_per_decision(pixels: int, repeats: int, size: dict[str, int] | None = None) -> dict[str, object]:
    """ms and GFLOP of one decision's networks (see the module docstring) and this CPU's GFLOP/s;
    ``size``: encoder_width and head_channels (default the paper's 64 and 256)."""
    size = size or {}
    rng = np.random.default_rng(0)
    heightmap = _heightmap(rng)
    cells = HEIGHTMAP_SHAPE[0] * HEIGHTMAP_SHAPE[1]
    where = np.argwhere(np.ones(HEIGHTMAP_SHAPE, bool))[np.sort(rng.choice(cells, pixels, replace=False))]
    bf16 = bf16_supported()
    precision = "bf16" if bf16 else "fp32"
    agent = HybridSAC(HybridSACConfig(use_bf16=bf16, **size))
    fp32 = HybridSAC(HybridSACConfig(use_bf16=False, **size))  # the FLOP counter sees F.linear, not the fused bf16 kernel
    runs, counted = _decision_networks(agent, heightmap, where), _decision_networks(fp32, heightmap, where)
    # This CPU's sustained rate in the inference precision: a large matmul, and the encoder at batch 16.
    dtype = torch.bfloat16 if bf16 else torch.float32
    a, b = torch.randn(2048, 2048, dtype=dtype), torch.randn(2048, 2048, dtype=dtype)
    batch = np.stack([_heightmap(rng) for _ in range(16)])
    x16 = agent._heightmaps(batch)
    encoder = agent.inference_networks().fcn(0, Primitive.GRASP)
    runs["matmul_2048"] = lambda: a @ b
    runs["encoder_batch16"] = torch.no_grad()(lambda: encoder.embed(x16))
    counted["encoder_batch16"] = lambda: fp32.networks.fcn(0, Primitive.GRASP).embed(fp32._heightmaps(batch))
    times = _timed_together(runs, repeats, 3)

    out: dict[str, object] = {"precision": precision, "candidate_pixels": pixels, "of_pixels": cells,
                              "parameters_per_fcn": sum(p.numel() for p in agent.networks.fcn(0, Primitive.GRASP).parameters())}
    for name in ("sparse_heads", "encoders_only", "whole_maps"):
        out[name] = {**times[name], "gflop": round(_flop_count(counted[name]), 3)}
    encoder_gflop = _flop_count(counted["encoder_batch16"])
    out["sustained_gflop_per_s"] = {
        "precision": precision,
        "matmul_2048": round(2 * 2048**3 / 1e9 / (times["matmul_2048"]["min_ms"] / 1e3), 1),
        "encoder_batch16": round(encoder_gflop / (times["encoder_batch16"]["min_ms"] / 1e3), 1),
        "encoder_batch16_gflop": round(encoder_gflop, 2),
        "from": "min_ms",
    }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    parser.add_argument("--repeats", type=int, default=20, help="timed act() calls per precision")
    parser.add_argument("--update-repeats", type=int, default=3, help="timed update() calls per precision (0: none)")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--skip-fp32-update", action="store_true", help="fp32 updates take seconds each")
    parser.add_argument("--variants", default="", help=f"comma-separated from {sorted(VARIANTS)}: update A/B")
    parser.add_argument("--precision", choices=("auto", "bf16", "fp32"), default="auto",
                        help="of the --variants updates; auto: bf16 where this CPU has it natively, else fp32")
    parser.add_argument("--network", action="store_true", help="only the networks of one greedy decision")
    parser.add_argument("--pixels", type=int, default=760, help="--network: candidate pixels of the sparse heads")
    parser.add_argument("--sizes", default="64x256", help="network sizes, ENCODER_WIDTHxHEAD_CHANNELS, comma-separated "
                        "(--network: one block each; --variants: each variant at each size); the paper's is 64x256")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    sizes = parse_sizes(args.sizes)
    if args.network:
        blocks = {size_name(size): network_per_decision(args.pixels, args.repeats, size) for size in sizes}
        print(json.dumps({"cpu": platform.processor() or platform.machine(), "torch": torch.__version__,
                          "threads": torch.get_num_threads(),
                          "network_per_decision": blocks[size_name(sizes[0])] if len(sizes) == 1 else blocks},
                         indent=2))
        return

    rng = np.random.default_rng(0)
    memory = ReplayMemory(64, HEIGHTMAP_SHAPE, seed=0)
    for i in range(64):
        p = Primitive(i % 2)
        nxt = _heightmap(rng)
        objects = nxt[3] > 0.01  # the next state's object pixels, as training stores them
        memory.add(_heightmap(rng), p, (int(rng.integers(60)), int(rng.integers(80))), rng.uniform(-1, 1, ACTION_DIMS[p]),
                   float(i % 3 == 0 and p == Primitive.GRASP), nxt, bool(i % 5 == 0), i % 2,
                   next_masks=np.stack([objects, objects]), effective=bool(i % 4 == 1))
    states = [_heightmap(rng) for _ in range(8)]

    result: dict[str, object] = {
        "cpu": platform.processor() or platform.machine(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "bf16_supported": bf16_supported(),
        "batch_size": args.batch_size,
        "heightmap": list(HEIGHTMAP_SHAPE),
    }
    # bf16 without native support is emulated, several times slower than fp32: timed only on request
    variant_bf16 = {"auto": bf16_supported(), "bf16": True, "fp32": False}[args.precision]
    precisions = (("bf16", True), ("fp32", False)) if bf16_supported() or variant_bf16 else (("fp32", False),)
    result["variants_precision"] = "bf16" if variant_bf16 else "fp32"
    agent = HybridSAC(HybridSACConfig(batch_size=args.batch_size, use_bf16=True))
    result["parameters_per_fcn"] = sum(p.numel() for p in agent.networks.fcn(0, Primitive.GRASP).parameters())
    counter = iter(range(10**9))
    for name, bf16 in precisions:
        # Each lambda is timed at once; binding the loop's values keeps it so if that changes.
        act = lambda bf16=bf16: agent.act(states[next(counter) % len(states)], t=0, bf16=bf16)
        result[f"act_{name}"] = _timed(act, args.repeats, 3)
    for name, bf16 in precisions:
        if args.update_repeats <= 0 or (name == "fp32" and args.skip_fp32_update):
            continue
        learner = HybridSAC(HybridSACConfig(batch_size=args.batch_size, use_bf16=bf16))
        batches = [memory.sample(args.batch_size) for _ in range(args.update_repeats + 1)]
        it = iter(batches)
        result[f"update_{name}"] = _timed(lambda learner=learner, it=it: learner.update(next(it)), args.update_repeats, 1)
    updates = {}
    for variant, size in itertools.product([v.strip() for v in args.variants.split(",") if v.strip()], sizes):
        if variant not in VARIANTS:
            parser.error(f"--variants: {variant!r} is not one of {sorted(VARIANTS)}")
        cfg = HybridSACConfig(batch_size=args.batch_size, use_bf16=variant_bf16, **{**VARIANTS[variant], **size})
        learner = HybridSAC(cfg)
        share = cfg.shift_share if cfg.balance_per_primitive else None
        sampler = np.random.default_rng(1)  # the same batches for every variant
        batches = [memory.sample(args.batch_size, rng=sampler, shift_share=share)
                   for _ in range(args.update_repeats + 1)]
        it = iter(batches)
        label = variant if len(sizes) == 1 else f"{variant}@{size_name(size)}"
        updates[f"update_{result['variants_precision']}_{label}"] = lambda learner=learner, it=it: learner.update(next(it))
    # in turns, one update of each variant after the other, so that each sees the same load of a shared CPU
    result.update(_timed_together(updates, args.update_repeats, 1))
    paper, ours = (f"update_{result['variants_precision']}_{v}" for v in ("paper", "ours"))
    if paper in result and ours in result:
        result["ours_updates_per_hour_over_paper"] = round(result[paper]["median_ms"] / result[ours]["median_ms"], 2)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
