"""Where a training run's rejected actions come from: its learner (the run's checkpoint, read only)
plays env steps epsilon-greedy as a training worker does, and each decision of the learner is checked
the way the worker checks it. Prints one JSON line per learner decision (primitive, source, whether
the check passed and why, the handoff note, the exploration's counters), one per transition, then counts.

    python benchmarks/explore_rejections.py runs/ab14/new --steps 80 --env-step 830   # the run's epsilon there
    python benchmarks/explore_rejections.py runs/ab14/new --steps 40 --learner-only
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import torch

from picking.training import TrainConfig
from picking.workers import EnvWorker


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a `picking-cli train --out` folder (only read)")
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--env-step", type=int, default=5000, help="env step whose epsilon the worker uses")
    p.add_argument("--learner-only", action="store_true", help="epsilon 0: every decision the learner's")
    p.add_argument("--seed-offset", type=int, default=99, help="added to the run's seed: episodes it has not played")
    args = p.parse_args()
    if not (args.run / "checkpoint.pt").is_file():
        p.error(f"{args.run}: no checkpoint.pt (not a training run folder)")
    cfg = TrainConfig(**json.loads((args.run / "config.json").read_text()))
    # The worker's own learner, as a Ray worker has it; acting needs the weights, not the replay memory.
    worker = EnvWorker(cfg.scene, cfg.algo, 0, cfg.seed + args.seed_offset, cfg.heuristic_noise,
                       heuristic_random_yaw=cfg.heuristic_random_yaw, heuristic_fallback=cfg.heuristic_fallback,
                       policy=cfg.policy)
    learner = worker.learner
    learner.load_state_dict(torch.load(args.run / "checkpoint.pt", map_location="cpu", weights_only=True)["learner"])
    if args.learner_only:
        learner.config.epsilon = lambda step: 0.0
    decisions, act = [], learner.act

    def logged(obs, *a, **kw):
        learner.last_exploration = None
        action = act(obs, *a, **kw)
        check = worker.env.validator.check(action, obs.heightmap)
        decisions.append({"decision": int(action.primitive), "source": action.source,
                          "feasible": bool(check.feasible), "reason": check.reason, "why": action.why,
                          **(learner.last_exploration or {})})
        print(json.dumps(decisions[-1]), flush=True)
        return action

    learner.act = logged
    transitions = worker.run(None, args.steps, args.env_step)["transitions"]
    for tr in transitions:
        print(json.dumps({"transition": {k: tr[k] for k in ("primitive", "source", "feasible", "learner_rejected",
                                                             "learner_primitive")}}))
    print(json.dumps({
        "learner_decisions": dict(collections.Counter(f"{d['source']} {'passed' if d['feasible'] else 'refused'}"
                                        + (f" ({d['why']})" if d["why"] else "") for d in decisions)),
        "transitions": dict(collections.Counter(f"{t['source']} {'ran' if t['feasible'] else 'refused'}"
                                  + (" (replacing a refused learner decision)" if t["learner_rejected"] else "")
                                  for t in transitions)),
    }, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
