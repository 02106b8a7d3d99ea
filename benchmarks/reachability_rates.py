"""How often the reachability map disagrees with the exact check, on held-out candidates.

Candidates: on the first observation of seeded episodes (seeds 2000 on, not the evaluation's 1000-1099),
pixels drawn on the objects (the grown mask) with uniformly drawn parameters, per primitive; only those
that pass the batch check count, since that is where the map is used. For each, the map's answer
(:meth:`Validator.reachable`) against the exact check's (:meth:`Validator.check`). Prints one JSON object:

* ``false_reject``: share of exact-feasible candidates the map rejects (feasible actions it prunes);
* ``false_accept``: share of exact-infeasible candidates the map passes (left to the exact check);
* ``arm_false_accept``: the same among those the exact check rejects for the arm (IK, joint path, arm
  collisions), the part the map is meant to answer;

    .venv/bin/python benchmarks/reachability_rates.py --episodes 10 --per-primitive 150 --out docs/results/reachability_rates.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from picking import action_space as A
from picking import atomic
from picking.action_space import Primitive
from picking.env import PickingEnv
from picking.perception import object_pixels
from picking.primitives import Action

ARM_REASONS = ("target:", "end:", "retreat:", "descent: no continuous", "pre:")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/random.yaml")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=2000)
    p.add_argument("--per-primitive", type=int, default=150, help="drawn candidates per primitive and episode")
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    env = PickingEnv(args.scene, mode="train")
    validator = env.validator
    rng = np.random.default_rng(args.seed)
    counts = {prim.name.lower(): {"exact_yes": 0, "exact_no": 0, "arm_no": 0, "false_reject": 0,
                                  "false_accept": 0, "arm_false_accept": 0} for prim in Primitive}
    reasons = {prim.name.lower(): {} for prim in Primitive}  # why the exact check rejected what the map passed
    for seed in range(args.seed, args.seed + args.episodes):
        obs, _ = env.reset(seed)
        heightmap = obs.heightmap
        pool = np.argwhere(object_pixels(obs.mask, 1))
        for prim in Primitive:
            pixels = pool[rng.integers(0, len(pool), args.per_primitive)]
            params = rng.uniform(-1, 1, (args.per_primitive, A.ACTION_DIMS[prim]))
            ok = validator.batch_feasible(prim, params, heightmap, pixels)
            pixels, params = pixels[ok], params[ok]
            reach = validator.reachable(prim, params, heightmap, pixels)
            c = counts[prim.name.lower()]
            for (r, col), a, mapped in zip(pixels, params, reach):
                result = validator.check(Action(prim, int(r), int(col), a), heightmap)
                arm = result.reason.startswith(ARM_REASONS)
                c["exact_yes" if result.feasible else "exact_no"] += 1
                c["arm_no"] += (not result.feasible) and arm
                c["false_reject"] += result.feasible and not mapped
                c["false_accept"] += (not result.feasible) and bool(mapped)
                c["arm_false_accept"] += (not result.feasible) and arm and bool(mapped)
                if not result.feasible and mapped:
                    why = result.reason.split(" (turned")[0]
                    reasons[prim.name.lower()][why] = reasons[prim.name.lower()].get(why, 0) + 1
    summary = {"scene": args.scene, "seeds": [args.seed, args.seed + args.episodes - 1], "map_key": validator.reachability.key}
    for name, c in counts.items():
        summary[name] = {**c,
                         "false_reject_rate": c["false_reject"] / max(c["exact_yes"], 1),
                         "false_accept_rate": c["false_accept"] / max(c["exact_no"], 1),
                         "arm_false_accept_rate": c["arm_false_accept"] / max(c["arm_no"], 1),
                         "false_accept_reasons": dict(sorted(reasons[name].items(), key=lambda kv: -kv[1]))}
    text = json.dumps(summary, indent=1)
    print(text)
    if args.out:
        atomic.write_text(args.out, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
