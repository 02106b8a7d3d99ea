"""Hand-eye calibration of the wrist camera with a ChArUco board (eye in hand).

The pieces, each usable on its own and tested on synthetic data with a known answer:

* :class:`picking.board.BoardSpec`: the board (squares, their size, the ArUco dictionary), its printable
  image and its model in the simulated cell (:mod:`picking.board`).
* :func:`board_pose`: the board's pose in the camera frame from one image (ChArUco corners, then PnP with
  the camera's intrinsics), with its reprojection error.
* :func:`solve_hand_eye`: the camera's pose in the hand frame from N pairs (hand pose in the robot base
  frame from the arm's kinematics, board pose in the camera frame), by ``cv2.calibrateHandEye`` with every
  method asked for; the one with the lowest reprojection error of every view's corners (the board fixed
  in the base) is kept, and the spread of the per-view board poses is reported beside it.
* :func:`extrinsic_yaml`: the scene file's ``camera.extrinsic`` block for the result.

The pose convention is the scene's: ``camera.extrinsic`` is the pose of the D415's ``depth_optical`` frame
(Drake's camera convention: x right, y down, z forward) in the ``panda_hand`` frame.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from pydrake.all import RigidTransform, RollPitchYaw, RotationMatrix

from picking.board import BoardSpec, X_bin_board, board_spec

METHODS = {"tsai": cv2.CALIB_HAND_EYE_TSAI, "park": cv2.CALIB_HAND_EYE_PARK, "horaud": cv2.CALIB_HAND_EYE_HORAUD,
           "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS}


@dataclasses.dataclass
class BoardObservation:
    X_CB: RigidTransform  # the board (its corner-origin frame, z out of the printed face) in the camera frame
    corners: int  # ChArUco corners used
    reprojection_px: float  # RMS reprojection error of those corners
    object_points: np.ndarray | None = None  # (N, 3) the corners in the board frame
    image_points: np.ndarray | None = None  # (N, 2) where they were found, px


def board_pose(image: np.ndarray, spec: BoardSpec, K: np.ndarray, dist: np.ndarray | None = None,
               min_corners: int = 6) -> BoardObservation | None:
    """The board's pose in the camera from one image (grey or RGB); None when fewer than ``min_corners``
    corners are found."""
    grey = image if image.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)
    board = spec.board()
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(grey)
    if ids is None or len(ids) < min_corners:
        return None
    obj, img = board.matchImagePoints(corners, ids)
    dist = np.zeros(5) if dist is None else np.asarray(dist, float)
    ok, rvec, tvec = cv2.solvePnP(obj, img, np.asarray(K, float), dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return None
    projected, _ = cv2.projectPoints(obj, rvec, tvec, np.asarray(K, float), dist)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - img.reshape(-1, 2)) ** 2, axis=1))))
    R, _ = cv2.Rodrigues(rvec)
    return BoardObservation(RigidTransform(RotationMatrix(R), tvec.ravel()), len(ids), rms,
                            obj.reshape(-1, 3), img.reshape(-1, 2))


@dataclasses.dataclass
class HandEyeResult:
    X_HC: RigidTransform  # camera (depth_optical) in the hand frame
    method: str
    spread_mm: float  # RMS distance of the per-view board positions in the base frame from their mean
    spread_deg: float  # RMS angle of the per-view board orientations from their mean
    per_method: dict[str, dict[str, float]]  # every method's spread (and reprojection error, when given)
    reprojection_px: float | None = None  # RMS of every view's corners reprojected through the solution


def _spread(X_BH: list[RigidTransform], X_CB: list[RigidTransform], X_HC: RigidTransform) -> tuple[float, float]:
    boards = [h @ X_HC @ c for h, c in zip(X_BH, X_CB)]
    p = np.array([b.translation() for b in boards])
    mm = 1e3 * float(np.sqrt(np.mean(np.sum((p - p.mean(0)) ** 2, axis=1))))
    R0 = boards[0].rotation()
    angles = [RotationMatrix(R0.inverse() @ b.rotation()).ToAngleAxis().angle() for b in boards]
    mean = np.mean(angles)
    deg = float(np.degrees(np.sqrt(np.mean((np.array(angles) - mean) ** 2))))
    return mm, deg


def board_in_base(X_BH: list[RigidTransform], X_CB: list[RigidTransform], X_HC: RigidTransform) -> RigidTransform:
    """The board's pose in the robot base frame that the solution gives, averaged over the views."""
    boards = [h @ X_HC @ c for h, c in zip(X_BH, X_CB)]
    R = RotationMatrix(_orthonormal(sum(b.rotation().matrix() for b in boards)))
    return RigidTransform(R, np.mean([b.translation() for b in boards], axis=0))


def _reprojection(X_BH, X_HC, observations, K) -> float:
    """RMS pixel error of every view's corners when the board is where the solution puts it on average (one
    board pose in the base for all views) and each view's camera where the solution and the arm put it."""
    X_B_board = board_in_base(X_BH, [o.X_CB for o in observations], X_HC)
    errors = []
    for h, o in zip(X_BH, observations):
        X_CB = X_HC.inverse() @ h.inverse() @ X_B_board
        rvec, _ = cv2.Rodrigues(X_CB.rotation().matrix())
        projected, _ = cv2.projectPoints(o.object_points, rvec, X_CB.translation(), np.asarray(K, float), np.zeros(5))
        errors.append(np.sum((projected.reshape(-1, 2) - o.image_points) ** 2, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(errors))))


def solve_hand_eye(X_BH: list[RigidTransform], X_CB: list[RigidTransform],
                   methods: tuple[str, ...] = ("tsai", "park"), observations: list | None = None,
                   K: np.ndarray | None = None) -> HandEyeResult:
    """The camera's pose in the hand from N >= 3 views: ``X_BH`` the hand in the robot base frame (the arm's
    kinematics), ``X_CB`` the board in the camera frame (:func:`board_pose`), the board fixed in the base.
    With the views' ``observations`` (their corners) and the intrinsics ``K`` the method kept is the one with
    the lowest reprojection error; without, the one whose board poses agree best."""
    if len(X_BH) != len(X_CB) or len(X_BH) < 3:
        raise ValueError(f"hand-eye calibration needs >= 3 paired views, got {len(X_BH)} and {len(X_CB)}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown hand-eye method {unknown[0]!r}; choose from {', '.join(METHODS)}")
    R_g = [X.rotation().matrix() for X in X_BH]
    t_g = [X.translation().reshape(3, 1) for X in X_BH]
    R_t = [X.rotation().matrix() for X in X_CB]
    t_t = [X.translation().reshape(3, 1) for X in X_CB]
    best, best_score, per_method = None, float("inf"), {}
    for name in methods:
        R, t = cv2.calibrateHandEye(R_g, t_g, R_t, t_t, method=METHODS[name])
        X_HC = RigidTransform(RotationMatrix(_orthonormal(R)), np.asarray(t, float).ravel())
        mm, deg = _spread(X_BH, X_CB, X_HC)
        per_method[name] = {"spread_mm": round(mm, 3), "spread_deg": round(deg, 4)}
        px = None
        if observations is not None and K is not None:
            px = _reprojection(X_BH, X_HC, observations, K)
            per_method[name]["reprojection_px"] = round(px, 3)
        score = px if px is not None else mm
        if score < best_score:
            best, best_score = HandEyeResult(X_HC, name, mm, deg, per_method, px), score
    return best


def _orthonormal(R: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(np.asarray(R, float))
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt


def extrinsic_yaml(X_HC: RigidTransform) -> str:
    """The ``camera.extrinsic`` block of a scene file for ``X_HC`` (xyz in m, rpy in degrees)."""
    xyz = X_HC.translation()
    rpy = np.degrees(RollPitchYaw(X_HC.rotation()).vector())
    fmt = lambda v: "[" + ", ".join(f"{x:.6f}" for x in v) + "]"
    return f"camera:\n  extrinsic:\n    xyz: {fmt(xyz)}\n    rpy_deg: {fmt(rpy)}\n"


# ---------------------------------------------------------------------------- calibrating the cell
HAND_FRAME = "panda_hand"


def viewpoints(X_W_target: np.ndarray, n: int, rng: np.random.Generator, X_WC_reference: RigidTransform,
               heights=(0.35, 0.55), offset: float = 0.1, roll: float = 0.6) -> list[RigidTransform]:
    """``n`` camera poses looking at the point ``X_W_target`` (m, world) from ``heights`` above it, up to
    ``offset`` to the side and turned by up to ``roll`` rad about the viewing axis from the reference
    (the observation pose's) image orientation."""
    target = np.asarray(X_W_target, float)
    poses = []
    for _ in range(n):
        p = target + [rng.uniform(-offset, offset), rng.uniform(-offset, offset), rng.uniform(*heights)]
        z = (target - p) / np.linalg.norm(target - p)
        x_ref = X_WC_reference.rotation().matrix()[:, 0]
        x = x_ref - z * (x_ref @ z)
        x /= np.linalg.norm(x)
        R = RotationMatrix(np.column_stack([x, np.cross(z, x), z])) @ RotationMatrix.MakeZRotation(rng.uniform(-roll, roll))
        poses.append(RigidTransform(R, p))
    return poses


SAMPLES = "samples.npz"  # a calibration's views: colour images, measured joints, the camera's K and distortion
SAMPLES_FORMAT = "picking.calibration/1"


VIEW_SETTLE = 0.5  # s the real arm rests at a viewpoint before its image is taken (no motion blur)


def calibrate(scene, poses: int = 12, seed: int = 0, methods: tuple[str, ...] = ("tsai", "park"),
              max_tries: int = 60, image_noise: float = 0.0, samples_dir=None, station=None) -> dict:
    """Hand-eye calibration: the arm visits up to ``poses`` collision-checked viewpoints over the scene's
    board, the board is detected in each colour image, and the camera's pose in the hand is solved
    (:func:`solve_views`). Returns the result, the per-view figures and the error against the scene's own
    ``camera.extrinsic`` (in simulation the truth; on the real cell the extrinsic in use).

    ``station``: the simulated cell when None (the arm is set at each viewpoint); a real cell's station
    (:func:`picking.hardware.station.make_hardware_station`) is driven there through free space as a session
    drives it (straight TCP lines through the diff IK, the camera's own intrinsics and lens distortion).
    ``image_noise``: Gaussian noise (grey levels, 0-255) added to every colour image, the renderer's images
    being noise-free. ``samples_dir``: every used view (image, measured joints) and the camera's intrinsics
    are also written to ``samples_dir/samples.npz`` for :func:`solve_from_samples`."""
    from picking.cell import CAMERA_FRAME, TCP_FRAME, camera_cores
    from picking.execution import Executor
    from picking.robot import HAND_OPEN, solve_arm_ik
    from picking.scenario import load_scenario
    from picking.station import make_station
    from picking.station_interface import SimulatedStation
    from picking.validation import Validator

    scenario = load_scenario(scene) if not hasattr(scene, "board") else scene
    if not scenario.board.enabled:
        raise ValueError(f"{scenario.source}: field 'board.enabled' is false; calibration needs the board")
    station = make_station(scenario) if station is None else station
    simulated = isinstance(station, SimulatedStation)
    if simulated:
        K, dist = camera_cores(scenario)[0].core().intrinsics().intrinsic_matrix(), np.zeros(5)  # no lens model
    else:
        k = station.intrinsics()
        K = np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]])
        dist = np.asarray(getattr(station.camera, "distortion", np.zeros(5)), float)
        executor, fk = Executor(station, teleport=False), station.control_plant.CreateDefaultContext()
    validator = Validator(scenario)
    spec = board_spec(scenario.board)
    board_centre = (station.X_W_source_bin @ X_bin_board(scenario.board) @ RigidTransform(
        [spec.size[0] / 2, spec.size[1] / 2, 0.0])).translation()
    rng = np.random.default_rng(seed)
    images, joints, found, skipped = [], [], [], {"no IK": 0, "collision": 0, "board not found": 0}
    for X_WC in viewpoints(board_centre, max_tries, rng, station.X_WC_observation):
        if len(images) == poses:
            break
        q = solve_arm_ik(station.control_plant, CAMERA_FRAME, X_WC, station.q_observation, station.q_observation, 0.1)
        if q is None:
            skipped["no IK"] += 1
            continue
        if validator.arm_collides(q, HAND_OPEN):
            skipped["collision"] += 1
            continue
        if simulated:
            station.set_arm(q, width=HAND_OPEN)
        else:
            station.control_plant.SetPositions(fk, q)
            executor.go_to(q, station.control_plant.GetFrameByName(TCP_FRAME).CalcPoseInWorld(fk), HAND_OPEN)
            executor.hold(VIEW_SETTLE)
        rgb = station.capture()["rgb"]
        if image_noise > 0:
            rgb = np.clip(rgb + rng.normal(0.0, image_noise, rgb.shape), 0, 255).astype(np.uint8)
        seen = board_pose(rgb, spec, K, dist)
        if seen is None:
            skipped["board not found"] += 1
            continue
        found.append(seen)
        images.append(rgb)
        joints.append(station.arm_positions())  # the measured joints where the image was taken
    if samples_dir is not None and images:
        save_samples(samples_dir, images, joints, K, dist)
    report = solve_views(scenario, images, joints, K, dist, methods, skipped, found)
    return {"poses": len(images), "seed": seed, "image_noise": image_noise, "cell": "simulated" if simulated
            else "real", **report}


def save_samples(folder, images, joints, K, dist) -> None:
    """The views of a calibration into ``folder/samples.npz`` (atomically): images (N, H, W, 3) uint8, the
    measured joints (N, 7) rad, the camera matrix K and its distortion coefficients."""
    from pathlib import Path

    from picking import atomic

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    atomic.savez(folder / SAMPLES, format=np.array(SAMPLES_FORMAT), images=np.stack(images).astype(np.uint8),
                 joints=np.stack(joints).astype(np.float64), K=np.asarray(K, np.float64),
                 dist=np.asarray(dist, np.float64))


def solve_from_samples(scene, folder, methods: tuple[str, ...] = ("tsai", "park")) -> dict:
    """The calibration solved offline from ``folder/samples.npz`` (:func:`save_samples`), with the camera
    matrix and lens distortion stored there: the same report as :func:`calibrate`'s."""
    from pathlib import Path

    from picking.scenario import load_scenario

    scenario = load_scenario(scene) if not hasattr(scene, "board") else scene
    path = Path(folder) / SAMPLES if Path(folder).is_dir() else Path(folder)
    try:
        with np.load(path, allow_pickle=False) as data:  # never unpickle a user's file
            if str(data["format"]) != SAMPLES_FORMAT:
                raise ValueError(f"format {data['format']}, not {SAMPLES_FORMAT}")
            images, joints, K, dist = data["images"], data["joints"], data["K"], data["dist"]
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"--from-samples {path}: not the samples of picking-cli calibrate --save-samples "
                         f"({e})") from None
    report = solve_views(scenario, list(images), list(joints), K, dist, methods, {})
    return {"poses": len(images), "samples": str(path), **report}


def solve_views(scenario, images, joints, K, dist, methods, skipped, observations=None) -> dict:
    """The hand-eye solution from views (colour image, measured joints) of the scene's board: the board
    found in each image (:func:`board_pose`, with the lens distortion ``dist``; ``observations`` where the
    caller has found it already), the hand by the arm's kinematics, :func:`solve_hand_eye`; the report, with
    the error against the scene's ``camera.extrinsic`` and of the board's pose in the base against the
    scene's (what the simulator knows)."""
    from picking.cell import CAMERA_FRAME, cell_frames, pose_to_transform
    from picking.robot import make_control_plant

    spec = board_spec(scenario.board)
    plant = make_control_plant(scenario)
    fk = plant.CreateDefaultContext()
    hand, camera = plant.GetFrameByName(HAND_FRAME), plant.GetFrameByName(CAMERA_FRAME)
    X_BH, X_CB, seen, views = [], [], [], []
    if observations is None:
        observations = [board_pose(image, spec, K, dist) for image in images]
    for found, q in zip(observations, joints):
        if found is None:
            skipped["board not found"] = skipped.get("board not found", 0) + 1
            continue
        plant.SetPositions(fk, np.asarray(q, float))
        X_BH.append(hand.CalcPoseInWorld(fk))
        X_CB.append(found.X_CB)
        seen.append(found)
        views.append({"corners": found.corners, "reprojection_px": round(found.reprojection_px, 3),
                      "camera_height_m": round(float(camera.CalcPoseInWorld(fk).translation()[2]), 3)})
    if len(X_CB) < 3:
        raise RuntimeError(f"only {len(X_CB)} usable views ({skipped})")
    result = solve_hand_eye(X_BH, X_CB, methods, seen, K)
    truth = pose_to_transform(scenario.camera.extrinsic)
    board = board_in_base(X_BH, X_CB, result.X_HC)
    X_W_board = cell_frames(scenario)[0] @ X_bin_board(scenario.board)
    angle = RotationMatrix(truth.rotation().inverse() @ result.X_HC.rotation()).ToAngleAxis().angle()
    return {
        "scene": str(scenario.source), "method": result.method,
        "per_method": result.per_method, "spread_mm": round(result.spread_mm, 3),
        "reprojection_px": round(result.reprojection_px, 3),
        "spread_deg": round(result.spread_deg, 4),
        "extrinsic": {"xyz": [round(float(v), 6) for v in result.X_HC.translation()],
                      "rpy_deg": [round(float(v), 4) for v in np.degrees(RollPitchYaw(result.X_HC.rotation()).vector())]},
        "board_in_base": {"xyz": [round(float(v), 5) for v in board.translation()],
                          "rpy_deg": [round(float(v), 3) for v in np.degrees(RollPitchYaw(board.rotation()).vector())]},
        "board_in_base_error_mm": round(1e3 * float(np.linalg.norm(board.translation() - X_W_board.translation())), 3),
        "error_vs_scene_mm": round(1e3 * float(np.linalg.norm(result.X_HC.translation() - truth.translation())), 3),
        "error_vs_scene_deg": round(float(np.degrees(angle)), 4),
        "views": views, "skipped": skipped, "X_HC": result.X_HC,
    }
