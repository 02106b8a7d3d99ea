"""Soak: many evaluation episodes in one process, and whether its resident memory grows.

One env and one policy are built once, as `picking-cli eval --workers 1` does, and run episode after
episode (seeds ``--seed`` on). Resident memory (RSS) is read after the first episode (the start: the
simulator, renderer and networks are built and warm) and then every ``--every`` episodes; the result is the
growth from the start to the end, and it fails (exit 1) above ``--limit`` percent.

    python benchmarks/soak.py --episodes 300 --policy models/policies/default.pt --scene random --out docs/results/soak.json
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from cli.arguments import non_negative_int, positive_int  # noqa: E402  (after the repo is on the path)


def rss_mib() -> float:
    import psutil

    gc.collect()
    return psutil.Process().memory_info().rss / 2**20


def soak(scene: str, policy_spec: str, episodes: int, seed: int, every: int, progress: bool = True,
         partial=None) -> dict:
    """``partial(result)`` is called with the result so far after every memory reading (a run stopped early
    still leaves its readings)."""
    from picking.env import PickingEnv
    from picking.evaluation import run_episode
    from picking.policies import make_policy

    start = time.perf_counter()
    env = PickingEnv(scene, mode="train")
    policy = make_policy(policy_spec, env, seed=seed, warm_up=True)
    records, samples = [], []
    for i in range(episodes):
        records.append(run_episode(env, policy, seed + i))
        if i == 0 or (i + 1) % every == 0 or i == episodes - 1:
            samples.append({"episode": i + 1, "rss_mib": round(rss_mib(), 1),
                            "wall_s": round(time.perf_counter() - start, 1)})
            if progress:
                print(f"soak: {i + 1}/{episodes} episodes, RSS {samples[-1]['rss_mib']:.0f} MiB", file=sys.stderr,
                      flush=True)
            if partial is not None:
                partial(_result(scene, policy_spec, episodes, seed, records, samples, start))
    return _result(scene, policy_spec, episodes, seed, records, samples, start)


def _result(scene, policy_spec, episodes, seed, records, samples, start) -> dict:
    from picking.evaluation import METRICS, metrics

    first, last = samples[0]["rss_mib"], samples[-1]["rss_mib"]
    summary = metrics(records)
    return {"scene": scene, "policy": policy_spec, "episodes": episodes, "episodes_run": len(records), "seed": seed,
            "rss_start_mib": first, "rss_end_mib": last, "growth_percent": round(100.0 * (last - first) / first, 2),
            "samples": samples, "metrics": {k: round(summary[k], 2) for k in METRICS},
            "wall_s": round(time.perf_counter() - start, 1)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="random", help="scene file or name in scenes/ (default: random)")
    p.add_argument("--policy", default="heuristic", help="policy file, or heuristic / random (default: heuristic)")
    p.add_argument("--episodes", type=positive_int, default=300)
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the first episode")
    p.add_argument("--every", type=positive_int, default=25, help="episodes between memory readings")
    p.add_argument("--limit", type=float, default=10.0, help="largest allowed growth, percent (default: 10)")
    p.add_argument("--out", help="also write the JSON result to this file (atomically)")
    args = p.parse_args(argv)
    if args.out and not Path(args.out).parent.is_dir():
        p.error(f"--out: folder {Path(args.out).parent} does not exist")
    from picking.atomic import write_text
    from picking.policies import check_policy

    try:
        check_policy(args.policy)
    except (OSError, ValueError) as exc:
        p.error(f"--policy: {exc}")
    partial = (lambda r: write_text(args.out, json.dumps(r | {"finished": False}, indent=1) + "\n")) if args.out else None
    result = soak(args.scene, args.policy, args.episodes, args.seed, args.every, partial=partial)
    result["finished"] = True
    result["limit_percent"] = args.limit
    result["passed"] = result["growth_percent"] <= args.limit
    text = json.dumps(result, indent=1)
    if args.out:
        write_text(args.out, text + "\n")
    print(text)
    return 0 if result["passed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
