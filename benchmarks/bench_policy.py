"""Speed of the hybrid SAC policy on this machine; prints one JSON object.

ms per decision: ``HybridSAC.act`` on one 60x80 heightmap (both primitives' FCNs, full action and Q maps,
argmax), bf16 autocast + channels_last vs fp32. ms per update: ``HybridSAC.update`` on a batch of 16
(both step networks x both primitives, bootstrap targets, rotation augmentation, Adam), per precision.

    .venv/bin/python benchmarks/bench_policy.py [--threads 2] [--repeats 20] [--update-repeats 3]

``--variants`` times bf16 updates of learner variants on the same batches (A/B of the update's cost):
``paper`` (configuration.PAPER), each of our cheaper choices alone on top of it, and ``ours`` (the defaults).

    .venv/bin/python benchmarks/bench_policy.py --threads 1 --repeats 3 --update-repeats 6 --skip-fp32-update \\
        --variants paper,detached,own_states,bootstrap,last_shift,ours
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import numpy as np
import torch

from picking.action_space import ACTION_DIMS, HEIGHTMAP_SHAPE, Primitive
from picking.policies.hybrid_sac import HybridSAC, HybridSACConfig, ReplayMemory, bf16_supported
from picking.policies.hybrid_sac.configuration import PAPER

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    parser.add_argument("--repeats", type=int, default=20, help="timed act() calls per precision")
    parser.add_argument("--update-repeats", type=int, default=3, help="timed update() calls per precision (0: none)")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--skip-fp32-update", action="store_true", help="fp32 updates take seconds each")
    parser.add_argument("--variants", default="", help=f"comma-separated from {sorted(VARIANTS)}: bf16 update A/B")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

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
    agent = HybridSAC(HybridSACConfig(batch_size=args.batch_size, use_bf16=True))
    result["parameters_per_fcn"] = sum(p.numel() for p in agent.networks.fcn(0, Primitive.GRASP).parameters())
    counter = iter(range(10**9))
    for name, bf16 in (("bf16", True), ("fp32", False)):
        # Each lambda is timed at once; binding the loop's values keeps it so if that changes.
        act = lambda bf16=bf16: agent.act(states[next(counter) % len(states)], t=0, bf16=bf16)
        result[f"act_{name}"] = _timed(act, args.repeats, 3)
    for name, bf16 in (("bf16", True), ("fp32", False)):
        if args.update_repeats <= 0 or (name == "fp32" and args.skip_fp32_update):
            continue
        learner = HybridSAC(HybridSACConfig(batch_size=args.batch_size, use_bf16=bf16))
        batches = [memory.sample(args.batch_size) for _ in range(args.update_repeats + 1)]
        it = iter(batches)
        result[f"update_{name}"] = _timed(lambda learner=learner, it=it: learner.update(next(it)), args.update_repeats, 1)
    for variant in [v.strip() for v in args.variants.split(",") if v.strip()]:
        if variant not in VARIANTS:
            parser.error(f"--variants: {variant!r} is not one of {sorted(VARIANTS)}")
        cfg = HybridSACConfig(batch_size=args.batch_size, use_bf16=True, **VARIANTS[variant])
        learner = HybridSAC(cfg)
        share = cfg.shift_share if cfg.balance_per_primitive else None
        sampler = np.random.default_rng(1)  # the same batches for every variant
        batches = [memory.sample(args.batch_size, rng=sampler, shift_share=share)
                   for _ in range(args.update_repeats + 1)]
        it = iter(batches)
        result[f"update_bf16_{variant}"] = _timed(lambda learner=learner, it=it: learner.update(next(it)), args.update_repeats, 1)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
