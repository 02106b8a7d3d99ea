"""`picking-cli calibrate`: hand-eye calibration of the wrist camera with a ChArUco board in the source bin.

The arm visits collision-checked viewpoints over the board, the board is detected in each colour image, and
the camera's pose in the hand is solved (``picking/calibration.py``). The result is written as the
``camera.extrinsic`` block of a scene file; ``--check`` compares it with the scene's current extrinsic
instead, so a user knows when a cell needs recalibrating. A scene with a ``hardware:`` section calibrates the
real cell: the arm moves to each viewpoint through free space (after the operator's consent, within the
scene's limits; it ends held), the images are the D415's and the board is found with its lens distortion;
``--save-samples`` keeps every view for ``--from-samples`` to solve offline. Every argument is checked before
the arm moves; the estimate is printed before ``--out`` is written, so a file that cannot be written loses
nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from .arguments import non_negative_float, non_negative_int, positive_int


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="calibration", help="scene with a board: section (default: calibration)")
    p.add_argument("--poses", type=positive_int, default=12, help="viewpoints to use (default: 12, at least 3)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the viewpoints")
    p.add_argument("--methods", default="tsai,park", help="cv2.calibrateHandEye methods to compare")
    p.add_argument("--image-noise", type=non_negative_float, default=0.0,
                   help="Gaussian noise added to each colour image, grey levels 0-255 (default: 0, the render's)")
    p.add_argument("--out", help="write the camera.extrinsic block here (YAML, to paste into a scene)")
    p.add_argument("--check", action="store_true",
                   help="compare a fresh estimate with the scene's camera.extrinsic and report the difference")
    p.add_argument("--save-samples", metavar="DIR",
                   help="also keep every view (image, measured joints) and the camera's intrinsics in DIR/samples.npz")
    p.add_argument("--from-samples", metavar="DIR",
                   help="solve offline from the samples in DIR (with the camera's distortion stored there); no arm moves")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def _problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the arguments, before anything runs (None when nothing is)."""
    from picking.calibration import METHODS
    from picking.scenario import load_scenario

    if args.poses < 3:
        return "--poses must be at least 3"
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if not methods or unknown:
        return (f"--methods {args.methods!r}: {'unknown ' + ', '.join(unknown) if unknown else 'no method'}; "
                f"choose one or more of {', '.join(METHODS)} (comma-separated)")
    if args.out:
        out = Path(args.out)
        if out.is_dir():
            return f"--out {out} is a folder; give the path of the YAML file to write"
        if not out.parent.is_dir():
            return f"--out: folder {out.parent} does not exist"
        if not os.access(out.parent, os.W_OK):
            return f"--out: folder {out.parent} is not writable"
    scenario = load_scenario(args.scene)
    if args.from_samples and args.save_samples:
        return "--from-samples solves saved views; --save-samples saves new ones: give one of them"
    if args.from_samples and not Path(args.from_samples).exists():
        return f"--from-samples {args.from_samples}: no such folder or file"
    if args.from_samples:
        return None  # offline: the scene gives the board and the robot model, no cell is driven
    if scenario.hardware is not None and args.image_noise > 0:
        return "--image-noise is for the simulated cell; the real camera has its own"
    if not scenario.board.enabled:  # before a real cell is reached
        return f"{scenario.source}: field 'board.enabled' is false; calibration needs the board"
    return None


def _finite(value):
    """``value`` with NaN and infinity turned into None, so that the report is JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


class _HardwareStop(Exception):
    """The real arm was held, a pose refused or the operator said no (the message says which)."""


def _calibrate(args: argparse.Namespace, methods: tuple[str, ...]) -> dict:
    """In the simulated cell, or on the real one through its station (the arm ends held)."""
    from picking.calibration import calibrate
    from picking.scenario import load_scenario

    scenario = load_scenario(args.scene)
    kwargs = dict(poses=args.poses, seed=args.seed, methods=methods, image_noise=args.image_noise,
                  samples_dir=args.save_samples)
    if scenario.hardware is None:
        return calibrate(scenario, **kwargs)
    from picking.hardware.safety import OperatorAbort, OutsideWorkspace, SafetyStop
    from picking.hardware.station import make_hardware_station

    station = make_hardware_station(scenario)
    try:
        return calibrate(scenario, station=station, **kwargs)
    except (SafetyStop, OperatorAbort, OutsideWorkspace) as e:
        raise _HardwareStop(f"{type(e).__name__}: {e}") from None
    finally:
        station.close()


def main(args: argparse.Namespace) -> int:
    from picking import atomic
    from picking.calibration import extrinsic_yaml, solve_from_samples

    problem = _problem(args)
    if problem:
        print(f"picking-cli calibrate: {problem}", file=sys.stderr)
        return 2
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    try:
        if args.from_samples:
            report = solve_from_samples(args.scene, args.from_samples, methods)
        else:
            report = _calibrate(args, methods)
    except _HardwareStop as exc:
        print(f"picking-cli calibrate: stopped: {exc}", file=sys.stderr)
        return 3
    except (ValueError, RuntimeError) as exc:
        print(f"picking-cli calibrate: {exc}", file=sys.stderr)
        return 2
    X_HC = report.pop("X_HC")
    report = _finite(report)
    if args.out:
        report["out"] = args.out
    if args.json:
        print(json.dumps(report, indent=1, allow_nan=False), flush=True)
    else:
        e = report["extrinsic"]
        print(f"camera in hand: xyz {e['xyz']} m, rpy {e['rpy_deg']} deg ({report['method']}, {report['poses']} "
              f"views; board poses agree to {report['spread_mm']} mm / {report['spread_deg']} deg)")
        label = "differs from the scene's extrinsic by" if args.check else "against the scene's extrinsic:"
        print(f"{label} {report['error_vs_scene_mm']} mm, {report['error_vs_scene_deg']} deg", flush=True)
        print(extrinsic_yaml(X_HC), end="", flush=True)  # the estimate itself, whatever happens to --out
    if args.out:
        try:
            atomic.write_text(args.out, f"# picking-cli calibrate --scene {args.scene} --poses {args.poses} "
                              f"--seed {args.seed}: {report['method']}, board spread {report['spread_mm']} mm\n"
                              + extrinsic_yaml(X_HC))
        except OSError as exc:
            print(f"picking-cli calibrate: could not write --out {args.out}: {exc.strerror or exc}; the estimate "
                  "is printed above", file=sys.stderr)
            return 1
    if args.check:
        return 0 if report["error_vs_scene_mm"] <= 2.0 and report["error_vs_scene_deg"] <= 0.5 else 1
    return 0
