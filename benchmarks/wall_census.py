"""Objects against the walls and in the corners: which grasp and shift parameter sets can run, and which work?

For each case (a fixed scene with one object touching one wall, or two in a corner) the env is reset once
at a fixed seed; the object's pixels are the observation's change-detection mask. ``--samples`` parameter
sets per primitive, uniform in the normalized [-1, 1] ranges of ``picking/action_space.py``, each at a
uniformly drawn object pixel, go through the exact check (``Validator.check``). Rejections are counted
(a) by the check's stage, which is what the validator distinguishes, and (b) by the part and obstacle that
the point model hit, a diagnosis this script adds. Up to ``--execute`` feasible ones per primitive are run
from the same reset: a grasp succeeds when it holds the object (``info["success"]``); a shift succeeds when
the object's clearance from its nearest wall grows by at least 3 cm (true pose, simulation only).

    python benchmarks/wall_census.py --cases cube_at_wall,rod_at_wall,can_at_wall,cube_in_corner \\
        --samples 2000 --execute 30 --heuristic 10 --seed 0 --out out/wall_census.json

What the validator does not distinguish (so neither can the stage counts): its point model tests hand,
fingers and camera together at the pre-pose and hand and camera together on the descent, and walls, floor
and the heightmap (the objects) in one test; IK failures and joint limits are one reason (IK is solved
within the limits); on the descent the fingers are tested against the walls only (they are meant to touch
the objects, and the floor only stops the descent). The check stops at its first failing stage, so the stage
counts are first failures.
The part/obstacle counts re-run the point test per part and per obstacle on the pose where
the check stopped, using the validator's point sets (its private ``_points_hit``), on both yaw branches.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import re
import sys
import time
import zlib
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from cli.arguments import non_negative_int, positive_int  # noqa: E402  (after the repo is on the path)

DEFAULT_CASES = ("cube_at_wall", "rod_at_wall", "can_at_wall", "cube_in_corner")
SHIFT_AWAY = 0.03  # m the clearance from the nearest wall must grow for a shift to count as a success
TOUCHING = 0.005  # m: a wall closer than this to the object's surface at the start is "its" wall

# Stages of Validator.check in the order it runs them; a rejection is counted under the furthest stage
# that either yaw branch reached (the other branch failed earlier).
STAGES = ("pre-pose vs bin/objects", "descent: hand/camera vs bin/objects", "descent: fingers vs walls",
          "IK / joint limits (target)", "path continuity", "robot vs cell (SceneGraph)")
PART_HITS = tuple(f"{part} vs {what}" for what in ("wall/floor", "heightmap") for part in ("hand", "camera", "fingers"))
VALIDATOR_NOTE = ("The validator distinguishes the stage only: pre-pose and descent collisions of its point model "
                  "(hand, fingers and camera together at the pre-pose; hand and camera together on the descent, "
                  "walls, floor and heightmap in one test; fingers against the walls on the descent), IK within the "
                  "joint limits (one reason for unreachable and limits), path continuity, and arm-vs-cell "
                  "collisions. It stops at the first failing stage (pre-pose, descent, IK, continuity, cell), so the "
                  "stage counts are first failures: a pose that hits a wall never reaches IK. The part/obstacle "
                  "columns are this benchmark's re-test of the point model.")


def stage_of(reason: str) -> int:
    """Index into STAGES of one yaw branch's reason string (see Validator._check_plan)."""
    if reason.startswith("pre-pose collides"):
        return 0
    if reason.startswith("descent: hand or camera"):
        return 1
    if reason.startswith("descent: a finger"):
        return 2
    if "out of reach" in reason:
        return 3
    if "no continuous joint path" in reason:
        return 4
    if "collide with the cell" in reason:
        return 5
    raise ValueError(f"unknown validator reason {reason!r}")


def branch_reasons(reason: str) -> list[str]:
    """The reasons of the two yaw branches ("A (turned 180 deg: B)"), or the one shared by both."""
    m = re.fullmatch(r"(.*) \(turned 180 deg: (.*)\)", reason)
    return [m.group(1), m.group(2)] if m else [reason, reason]


# ----------------------------------------------------------------------------- diagnosis of point hits
class PartPoints:
    """The validator's hand, camera and finger points (TCP frame), kept apart."""

    def __init__(self, validator):
        from picking.cell import TCP_FRAME
        from picking.validation_geometry import shape_points as _shape_points

        self.validator = validator
        plant, models = validator.plant, validator.models
        inspector = validator.scene_graph.model_inspector()
        default = plant.CreateDefaultContext()
        X_TW = plant.GetFrameByName(TCP_FRAME, models.hand).CalcPoseInWorld(default).inverse()
        camera = []
        for b in plant.GetBodyIndices(models.camera):
            body = plant.get_body(b)
            X_TB = X_TW @ plant.EvalBodyPoseInWorld(default, body)
            for g in plant.GetCollisionGeometriesForBody(body):
                pts = _shape_points(inspector.GetShape(g), inspector.GetPoseInFrame(g))
                camera.append((X_TB.rotation().matrix() @ pts.T).T + X_TB.translation())
        camera = np.vstack(camera) if camera else np.zeros((0, 3))
        body = validator.gripper_points(0.0, with_fingers=False)
        n = len(camera)
        # The validator stacks hand bodies, then camera bodies; check that before relying on it.
        if n == 0 or n > len(body) or not np.allclose(body[len(body) - n:], camera, atol=1e-9):
            raise RuntimeError("the validator's point sets changed: camera points not found at the end")
        self.hand, self.camera = body[: len(body) - n], camera

    def parts(self, width: float, fingers: bool) -> dict[str, np.ndarray]:
        out = {"hand": self.hand, "camera": self.camera}
        if fingers:
            out["fingers"] = self.validator.finger_points(width)
        return out

    def hits(self, plan, stage: int, heightmap: np.ndarray) -> set[str]:
        """Which part hit what, at the pose where the check's point test stopped this branch."""
        from picking.primitives import interpolate
        from picking.validation import DESCENT_SAMPLES

        v = self.validator
        if stage == 0:
            poses, parts = [plan.pre], self.parts(plan.width, fingers=True)
        else:
            body = v.gripper_points(plan.width, with_fingers=False)
            fingers = v.finger_points(plan.width)
            poses = [interpolate(plan.pre, plan.target, s) for s in np.linspace(0, 1, DESCENT_SAMPLES + 1)[1:]]
            poses = [X for X in poses if v._points_hit(_apply(X, body), heightmap).any()
                     or v._points_hit(_apply(X, fingers), None, floor=False).any()][:1]
            parts = self.parts(plan.width, fingers=True)
        found = set()
        for X in poses:
            for name, pts in parts.items():
                P = _apply(X, pts)
                wall = v._points_hit(P, None)
                any_hit = v._points_hit(P, heightmap)
                if wall.any():
                    found.add(f"{name} vs wall/floor")
                if (any_hit & ~wall).any():
                    found.add(f"{name} vs heightmap")
        return found


def _apply(X, pts: np.ndarray) -> np.ndarray:
    return (X.rotation().matrix() @ pts.T).T + X.translation()


# ----------------------------------------------------------------------------- true object geometry
def wall_clearances(station, obj) -> dict[str, float]:
    """Gap between the object's surface and each of the four walls (source bin frame, true pose), m."""
    from picking.cell import SOURCE_BIN_INNER

    X = station.object_pose_in_bin(obj)
    R, p = X.rotation().matrix(), X.translation()
    fam = obj.family
    if fam.shape == "box":
        half = np.asarray(fam.box_size(obj.size)) / 2
        extent = np.abs(R[:2, :]) @ half  # along bin x and y
    elif fam.shape == "cylinder":
        r, h = float(obj.size[0]), float(obj.size[1]) / 2
        a = np.abs(R[:2, 2])
        extent = h * a + r * np.sqrt(np.clip(1 - a ** 2, 0, 1))
    else:
        extent = np.full(2, float(obj.size[0]))
    hx, hy = SOURCE_BIN_INNER[0] / 2, SOURCE_BIN_INNER[1] / 2
    return {"+x": hx - (p[0] + extent[0]), "-x": (p[0] - extent[0]) + hx,
            "+y": hy - (p[1] + extent[1]), "-y": (p[1] - extent[1]) + hy}


# ----------------------------------------------------------------------------- one case
def corner_drag_params(rng: np.random.Generator, n: int, p_bin: np.ndarray) -> np.ndarray:
    """What if (``--corner-drag``): normalized shift parameters that tilt the hand toward the object's corner
    and drag away from it. The closing axis lies across the corner's diagonal (the housing's 204 mm along
    it, away from both walls), the tool z axis leans toward the corner by 20-85 degrees (pitch, about the
    closing axis) so that the fingertips land on the object while the housing stays over the bin's middle,
    roll within +-10 degrees; the push goes away from the corner (+-45 degrees), any distance."""
    from picking import action_space as A

    to_corner = np.arctan2(np.sign(p_bin[1]), np.sign(p_bin[0]))  # the bin frame is the world's, translated
    pitch = np.radians(rng.uniform(20.0, 85.0, n))
    # tool z = Rz(yaw) (-sin pitch, 0, -cos pitch): its horizontal part points along yaw + pi for pitch > 0
    yaw = to_corner + np.pi + np.radians(rng.uniform(-20.0, 20.0, n))
    roll = np.radians(rng.uniform(-10.0, 10.0, n))
    yaw, roll, pitch = A.wrap_yaws(yaw, roll, pitch)
    reach = A.SHIFT_PARAMETERS[3]  # distance
    distance = rng.uniform(reach.low, reach.high, n)
    direction = np.angle(np.exp(1j * (to_corner + np.pi + np.radians(rng.uniform(-45.0, 45.0, n)))))
    return A.normalize(A.Primitive.SHIFT, np.stack([roll, pitch, yaw, distance, direction], -1))


def run_case(name: str, args, primitives) -> dict:
    from picking import action_space as A
    from picking.env import PickingEnv
    from picking.primitives import Action

    t0 = time.perf_counter()
    env = PickingEnv(str(REPO / "scenes" / f"{name}.yaml"), mode="train")
    obs, _ = env.reset(args.seed)
    objects = env.station.active_objects()
    if len(objects) != 1:
        raise SystemExit(f"wall_census: scene {name} must hold exactly one object, it has {len(objects)}")
    (obj,) = objects
    before = wall_clearances(env.station, obj)
    touching = sorted(w for w, c in before.items() if c < TOUCHING)
    heightmap = obs.heightmap.copy()
    pixels = np.argwhere(obs.mask)
    if not len(pixels):
        raise SystemExit(f"wall_census: scene {name}: the change-detection mask is empty")
    parts = PartPoints(env.validator)
    rng = np.random.default_rng([args.seed, zlib.crc32(name.encode())])
    X = env.station.object_pose_in_bin(obj)
    case = {"scene": f"scenes/{name}.yaml", "seed": args.seed,
            "object": {"family": obj.family.name, "size": [float(s) for s in obj.size],
                       "position": [round(float(v), 4) for v in X.translation()],
                       "touching": touching, "clearance_mm": {k: round(1e3 * v, 1) for k, v in before.items()}},
            "mask_cells": int(len(pixels)), "primitives": {}}
    for prim in primitives:
        pname = prim.name.lower()
        picks = pixels[rng.integers(len(pixels), size=args.samples)]
        params = rng.uniform(-1.0, 1.0, size=(args.samples, A.ACTION_DIMS[prim]))
        if args.corner_drag and prim == A.Primitive.SHIFT:
            params = corner_drag_params(rng, args.samples, X.translation())
        stages, hits, reasons = collections.Counter(), collections.Counter(), collections.Counter()
        feasible, ms = [], []
        for (r, c), u in zip(picks, params):
            action = Action(prim, int(r), int(c), u, source="random")
            val = env.validator.check(action, heightmap)
            ms.append(val.ms)
            if val.feasible:
                feasible.append(action)
                continue
            reasons[val.reason] += 1
            branch = branch_reasons(val.reason)
            idx = [stage_of(b) for b in branch]
            stages[STAGES[max(idx)]] += 1
            found = set()
            for plan, k in zip((val.plan, val.plan.half_turned()), idx):
                if k <= 2:
                    found |= parts.hits(plan, k, heightmap)
            for h in found:
                hits[h] += 1
        n_ok = len(feasible)
        entry = {"sampled": args.samples, "feasible": n_ok, "rejected": args.samples - n_ok,
                 "feasible_share": round(n_ok / max(args.samples, 1), 4),
                 "stages": {s: stages[s] for s in STAGES}, "part_hits": {h: hits[h] for h in PART_HITS},
                 "reasons": dict(reasons.most_common()), "check_ms_mean": round(float(np.mean(ms)), 1),
                 "executions": []}
        chosen = rng.choice(n_ok, size=min(args.execute, n_ok), replace=False) if n_ok else []
        for k in sorted(chosen):
            action = feasible[int(k)]
            env.reset(args.seed)
            start = wall_clearances(env.station, obj)
            _, _, _, _, info = env.step(action)
            record = {"row": action.row, "col": action.col, "params": [round(float(v), 4) for v in action.params],
                      "physical": {n: round(v, 4) for n, v in action.physical().items()},
                      "feasible_again": bool(info["feasible"]), "contact": bool(info["contact"])}
            if prim == A.Primitive.GRASP:
                record["success"] = bool(info["success"])
                record["width"] = None if info["width"] is None else round(float(info["width"]), 4)
            else:
                after = wall_clearances(env.station, obj)
                gain_nearest = min(after.values()) - min(start.values())
                gain_own = max((after[w] - start[w] for w in touching), default=gain_nearest)
                record.update(success=bool(gain_nearest >= SHIFT_AWAY), effective=bool(info["effective"]),
                              clearance_gain_mm=round(1e3 * gain_nearest, 1),
                              away_from_one_wall=bool(gain_own >= SHIFT_AWAY))
            entry["executions"].append(record)
        runs = entry["executions"]
        entry["executed"] = len(runs)
        entry["succeeded"] = sum(r["success"] for r in runs)
        entry["success_share"] = round(entry["succeeded"] / len(runs), 3) if runs else None
        if prim == A.Primitive.SHIFT:
            entry["away_from_one_wall"] = sum(r["away_from_one_wall"] for r in runs)
        case["primitives"][pname] = entry
    if args.heuristic:
        case["heuristic"] = heuristic_arm(env, obj, args)
    case["wall_s"] = round(time.perf_counter() - t0, 1)
    return case


def heuristic_arm(env, obj, args) -> dict:
    """What the heuristic's own searches propose from the same reset, ``args.heuristic`` times (exploration
    noise 0.3, a seed each): its first action (a grasp when one is feasible) and its shift search alone
    (``HeuristicPolicy.propose_shift``), each executed and judged as above."""
    from picking import action_space as A
    from picking.policies.heuristic import HeuristicPolicy

    out = {}
    for kind in ("first action", "shift search"):
        runs = []
        for k in range(args.heuristic):
            obs, _ = env.reset(args.seed)
            policy = HeuristicPolicy(env.validator, seed=k, noise=0.3 if k else 0.0)
            start = wall_clearances(env.station, obj)
            action = policy.act(obs) if kind == "first action" else policy.propose_shift(obs)
            if action is None:
                runs.append({"proposed": False})
                continue
            _, _, _, _, info = env.step(action)
            after = wall_clearances(env.station, obj) if obj in env.station.active_objects() else None
            record = {"proposed": True, "primitive": action.primitive.name.lower(), "feasible": bool(info["feasible"]),
                      "physical": {n: round(v, 4) for n, v in action.physical().items()}}
            if action.primitive == A.Primitive.GRASP:
                record["success"] = bool(info["success"])
            else:
                gain = min(after.values()) - min(start.values())
                record.update(success=bool(gain >= SHIFT_AWAY), clearance_gain_mm=round(1e3 * gain, 1))
            runs.append(record)
        done = [r for r in runs if r["proposed"]]
        out[kind] = {"tries": len(runs), "proposed": len(done), "feasible": sum(r["feasible"] for r in done),
                     "succeeded": sum(r["success"] for r in done), "runs": runs}
    return out


# ----------------------------------------------------------------------------- output
def markdown(result: dict) -> str:
    lines = [VALIDATOR_NOTE, ""]
    for name, case in result["cases"].items():
        o = case["object"]
        lines += [f"### {name}: {o['family']} {o['size']} at {o['position']}, touching {', '.join(o['touching']) or '-'}"
                  f" ({case['mask_cells']} mask cells, {case['wall_s']} s)", ""]
        head = ["primitive", "sampled", "feasible"] + list(STAGES) + ["executed", "success"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for pname, e in case["primitives"].items():
            success = "-" if e["success_share"] is None else f"{e['succeeded']}/{e['executed']} ({e['success_share']:.0%})"
            if pname == "shift" and e["executed"]:
                success += f", {e['away_from_one_wall']} away from one wall"
            row = [pname, str(e["sampled"]), f"{e['feasible']} ({e['feasible_share']:.1%})"]
            row += [str(e["stages"][s]) for s in STAGES] + [str(e["executed"]), success]
            lines.append("| " + " | ".join(row) + " |")
        lines += ["", "Point-model hits among rejections (a rejection counts under every part/obstacle it hit, "
                  "on either yaw branch):", ""]
        head = ["primitive"] + list(PART_HITS)
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for pname, e in case["primitives"].items():
            lines.append("| " + " | ".join([pname] + [str(e["part_hits"][h]) for h in PART_HITS]) + " |")
        lines.append("")
        if "heuristic" in case:
            lines += ["The heuristic's searches from the same reset:", "",
                      "| proposal | tries | proposed | feasible | succeeded | shift gains, mm |", "|---|---|---|---|---|---|"]
            for kind, h in case["heuristic"].items():
                gains = [r["clearance_gain_mm"] for r in h["runs"] if "clearance_gain_mm" in r]
                kinds = sorted({r["primitive"] for r in h["runs"] if r["proposed"]})
                lines.append(f"| {kind} ({', '.join(kinds) or '-'}) | {h['tries']} | {h['proposed']} | {h['feasible']} "
                             f"| {h['succeeded']} | {', '.join(f'{g:.0f}' for g in gains) or '-'} |")
            lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", default=",".join(DEFAULT_CASES),
                   help="comma-separated scene names in scenes/, each with one object (default: the four wall cases)")
    p.add_argument("--samples", type=positive_int, default=2000, help="parameter sets per primitive and case")
    p.add_argument("--execute", type=non_negative_int, default=30, help="feasible ones run per primitive and case")
    p.add_argument("--primitives", default="grasp,shift")
    p.add_argument("--heuristic", type=non_negative_int, default=0,
                   help="also execute this many of the heuristic's own proposals per case (first action, shift search)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="env reset seed and sampling seed")
    p.add_argument("--shift-tilt", type=float, default=None, metavar="DEG",
                   help="what if: sample shift roll and pitch up to +-DEG degrees instead of the action space's "
                        "(changed in this process only; no policy acts in this benchmark)")
    p.add_argument("--corner-drag", action="store_true",
                   help="what if: shifts sampled tilted 20-85 degrees toward the object's corner, dragging away from "
                        "it (corner_drag_params; roll and pitch ranges widened to +-85 degrees in this process only)")
    p.add_argument("--json", action="store_true", help="print the JSON result instead of the tables")
    p.add_argument("--out", help="also write the JSON result to this file (atomically)")
    args = p.parse_args(argv)
    from picking import action_space
    from picking.action_space import Primitive
    from picking.atomic import write_text

    if args.corner_drag:
        if args.shift_tilt is not None:
            p.error("--corner-drag sets its own tilts; leave out --shift-tilt")
        args.shift_tilt = 85.0
    if args.shift_tilt is not None:
        if not 0 < args.shift_tilt < 90:
            p.error(f"--shift-tilt {args.shift_tilt}: degrees between 0 and 90 (exclusive)")
        tilt = np.radians(args.shift_tilt)
        ranges = list(action_space.SHIFT_PARAMETERS)
        for i in (0, 1):  # roll, pitch
            ranges[i] = dataclasses.replace(ranges[i], low=-tilt, high=tilt)
        action_space.PARAMETERS[Primitive.SHIFT] = tuple(ranges)

    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    for c in cases:
        if not (REPO / "scenes" / f"{c}.yaml").is_file():
            p.error(f"--cases: no scene scenes/{c}.yaml")
    names = [s.strip() for s in args.primitives.split(",") if s.strip()]
    for s in names:
        if s not in ("grasp", "shift"):
            p.error(f"--primitives: {s!r} is not one of ['grasp', 'shift']")
    if args.out and not Path(args.out).parent.is_dir():
        p.error(f"--out: folder {Path(args.out).parent} does not exist")
    primitives = [Primitive[s.upper()] for s in names]
    result = {"seed": args.seed, "samples": args.samples, "execute": args.execute, "heuristic": args.heuristic,
              "shift_tilt_deg": args.shift_tilt, "corner_drag": args.corner_drag,
              "shift_away_m": SHIFT_AWAY,
              "validator_note": VALIDATOR_NOTE, "cases": {}}
    for c in cases:
        result["cases"][c] = run_case(c, args, primitives)
        if not args.json:
            print(f"{c} done in {result['cases'][c]['wall_s']} s", file=sys.stderr, flush=True)
    text = json.dumps(result, indent=1)
    if args.out:
        write_text(args.out, text + "\n")
    print(text if args.json else markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
