"""`picking-cli calibrate`: hand-eye calibration of the wrist camera with a ChArUco board in the source bin.

The arm visits collision-checked viewpoints over the board, the board is detected in each colour image, and
the camera's pose in the hand is solved (``picking/calibration.py``). The result is written as the
``camera.extrinsic`` block of a scene file; ``--check`` compares it with the scene's current extrinsic
instead, so a user knows when a cell needs recalibrating. This drives the simulated station; a hardware
station plugs in through the same interface once it exists.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cli.arguments import non_negative_int, positive_int


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="calibration", help="scene with a board: section (default: calibration)")
    p.add_argument("--poses", type=positive_int, default=12, help="viewpoints to use (default: 12, at least 3)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the viewpoints")
    p.add_argument("--methods", default="tsai,park", help="cv2.calibrateHandEye methods to compare")
    p.add_argument("--image-noise", type=float, default=0.0,
                   help="Gaussian noise added to each colour image, grey levels 0-255 (default: 0, the render's)")
    p.add_argument("--out", help="write the camera.extrinsic block here (YAML, to paste into a scene)")
    p.add_argument("--check", action="store_true",
                   help="compare a fresh estimate with the scene's camera.extrinsic and report the difference")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def main(args: argparse.Namespace) -> int:
    from picking import atomic
    from picking.calibration import calibrate, extrinsic_yaml

    if args.poses < 3:
        print("picking-cli calibrate: --poses must be at least 3", file=sys.stderr)
        return 2
    if args.out and not Path(args.out).parent.is_dir():
        print(f"picking-cli calibrate: --out: folder {Path(args.out).parent} does not exist", file=sys.stderr)
        return 2
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    try:
        report = calibrate(args.scene, poses=args.poses, seed=args.seed, methods=methods, image_noise=args.image_noise)
    except (ValueError, RuntimeError) as exc:
        print(f"picking-cli calibrate: {exc}", file=sys.stderr)
        return 2
    X_HC = report.pop("X_HC")
    if args.out:
        atomic.write_text(args.out, f"# picking-cli calibrate --scene {args.scene} --poses {args.poses} "
                          f"--seed {args.seed}: {report['method']}, board spread {report['spread_mm']} mm\n"
                          + extrinsic_yaml(X_HC))
        report["out"] = args.out
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        e = report["extrinsic"]
        print(f"camera in hand: xyz {e['xyz']} m, rpy {e['rpy_deg']} deg ({report['method']}, {report['poses']} "
              f"views; board poses agree to {report['spread_mm']} mm / {report['spread_deg']} deg)")
        label = "differs from the scene's extrinsic by" if args.check else "against the scene's extrinsic:"
        print(f"{label} {report['error_vs_scene_mm']} mm, {report['error_vs_scene_deg']} deg")
    if args.check:
        return 0 if report["error_vs_scene_mm"] <= 2.0 and report["error_vs_scene_deg"] <= 0.5 else 1
    return 0
