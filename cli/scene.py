"""`picking-cli scene`: an overview image of the cell plus the wrist camera's RGB and depth images."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .arguments import non_negative_int


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="random", help="scene file or name in scenes/ (default: random)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="episode seed (default: 0)")
    p.add_argument("--out", default="out/scene", help="output folder (default: out/scene)")


def main(args: argparse.Namespace) -> int:
    import cv2

    from picking.reports import check_output_dir
    from picking.scenario import load_scenario
    from picking.station import make_station
    from picking.views import depth_to_colormap, overview_image

    scenario = load_scenario(args.scene)
    try:
        check_output_dir(args.out)  # before building the cell, not after
    except ValueError as e:
        print(f"picking-cli scene: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    station = make_station(scenario)
    build_s = time.perf_counter() - t0
    stats = station.reset(args.seed)
    capture = station.capture()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    images = {"wrist_rgb.png": cv2.cvtColor(capture["rgb"], cv2.COLOR_RGB2BGR),
              "wrist_depth.png": depth_to_colormap(capture["depth"]),
              "overview.png": cv2.cvtColor(overview_image(station), cv2.COLOR_RGB2BGR)}
    for name, image in images.items():
        if not cv2.imwrite(str(out / name), image):  # cv2 reports a failed write only by returning False
            print(f"picking-cli scene: could not write {out / name}", file=sys.stderr)
            return 1
    summary = {"scene": scenario.source, "seed": args.seed, "build_s": round(build_s, 3),
               **{k: (round(v, 3) if isinstance(v, float) else v) for k, v in stats.items()},
               "files": sorted(str(p) for p in out.glob("*.png"))}
    print(json.dumps(summary, indent=2))
    return 0
