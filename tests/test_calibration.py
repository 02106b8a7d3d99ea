"""Hand-eye calibration pieces on synthetic data with a known answer: the solver, board detection on an
image rendered from a known pose, and the scene block it writes."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.all import RigidTransform, RollPitchYaw, RotationMatrix

from picking.board import BoardSpec
from picking.calibration import board_pose, extrinsic_yaml, solve_hand_eye

TRUE_X_HC = RigidTransform(RollPitchYaw(np.radians([1.0, -2.0, 90.0])), [0.065, 0.004, 0.04])  # near the scene's
X_B_BOARD = RigidTransform(RollPitchYaw(0.0, 0.0, 0.1), [0.42, -0.1, 0.01])  # the board lying in the bin


def _views(n: int, rng: np.random.Generator) -> list[RigidTransform]:
    """Hand poses above the board, the camera looking down at it from different sides and tilts."""
    views = []
    for _ in range(n):
        tilt = RollPitchYaw(np.pi + rng.uniform(-0.35, 0.35), rng.uniform(-0.35, 0.35), rng.uniform(-np.pi, np.pi))
        p = X_B_BOARD.translation() + [0.1 + rng.uniform(-0.08, 0.08), 0.07 + rng.uniform(-0.08, 0.08),
                                       rng.uniform(0.35, 0.5)]
        views.append(RigidTransform(tilt, p))
    return views


def _angle_deg(a: RigidTransform, b: RigidTransform) -> float:
    return float(np.degrees(RotationMatrix(a.rotation().inverse() @ b.rotation()).ToAngleAxis().angle()))


@pytest.mark.parametrize("noise", [0.0, 1.0])
def test_solver_recovers_a_known_extrinsic(noise):
    rng = np.random.default_rng(0)
    X_BH = _views(12, rng)
    X_CB = []
    for h in X_BH:
        x = TRUE_X_HC.inverse() @ h.inverse() @ X_B_BOARD
        if noise:  # 0.5 mm and 0.1 deg per view, about what PnP on the D415 gives
            d = RigidTransform(RollPitchYaw(rng.normal(0, np.radians(0.1), 3)), rng.normal(0, 0.0005, 3))
            x = x @ d
        X_CB.append(x)
    result = solve_hand_eye(X_BH, X_CB, ("tsai", "park"))
    error_mm = 1e3 * np.linalg.norm(result.X_HC.translation() - TRUE_X_HC.translation())
    assert error_mm < (0.01 if not noise else 2.0) and _angle_deg(result.X_HC, TRUE_X_HC) < (0.01 if not noise else 0.5)
    assert set(result.per_method) == {"tsai", "park"} and result.method in ("tsai", "park")
    assert result.spread_mm < (0.01 if not noise else 3.0)
    with pytest.raises(ValueError, match="needs >= 3"):
        solve_hand_eye(X_BH[:2], X_CB[:2])


def test_board_pose_from_an_image_rendered_at_a_known_pose():
    import cv2

    spec = BoardSpec()
    ppm = 4000.0
    board_image = spec.image(ppm)
    W, H = 1280, 720
    K = np.array([[900.0, 0, W / 2], [0, 900.0, H / 2], [0, 0, 1]])
    X_CB = RigidTransform(RollPitchYaw(np.radians([12.0, -8.0, 5.0])), [-0.09, -0.06, 0.45])
    # Board point (x, y, 0) is board-image pixel (x, y) * ppm; its camera pixel is K (R [x y 0] + t).
    R, t = X_CB.rotation().matrix(), X_CB.translation()
    Hm = K @ np.column_stack([R[:, 0], R[:, 1], t]) @ np.diag([1 / ppm, 1 / ppm, 1.0])
    image = cv2.warpPerspective(board_image, Hm, (W, H), flags=cv2.INTER_AREA, borderValue=150)
    found = board_pose(image, spec, K)
    assert found is not None and found.corners >= 20 and found.reprojection_px < 0.5
    assert 1e3 * np.linalg.norm(found.X_CB.translation() - t) < 1.0 and _angle_deg(found.X_CB, X_CB) < 0.5
    assert board_pose(np.full((H, W), 150, np.uint8), spec, K) is None  # no board, no pose


def test_the_written_extrinsic_loads_with_the_scene_loader(tmp_path):
    from picking.cell import pose_to_transform
    from picking.scenario import load_scenario

    scene = tmp_path / "calibrated.yaml"
    scene.write_text("name: calibrated\nobjects:\n  placement: random\n  count: [1, 1]\n  families: [cube]\n"
                     + extrinsic_yaml(TRUE_X_HC))
    loaded = pose_to_transform(load_scenario(scene).camera.extrinsic)
    assert np.linalg.norm(loaded.translation() - TRUE_X_HC.translation()) < 1e-6
    assert _angle_deg(loaded, TRUE_X_HC) < 1e-4


def test_board_pose_on_a_drake_render_of_the_board_mesh(tmp_path):
    """The textured board as the simulated cell will show it, rendered by Drake's RenderEngineVtk from a known
    camera pose, detected to better than 1 mm and 0.3 degrees."""
    from pydrake.all import (
        AddMultibodyPlantSceneGraph,
        CameraConfig,
        DiagramBuilder,
        MakeRenderEngineVtk,
        Parser,
        RenderEngineVtkParams,
        RgbdSensor,
    )

    from picking.board import X_QUAD_BOARD, write_board_mesh

    spec = BoardSpec()
    obj = write_board_mesh(tmp_path, spec)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    sdf = (f'<?xml version="1.0"?><sdf version="1.9"><model name="board"><link name="board"><visual name="face">'
           f"<geometry><mesh><uri>file://{obj}</uri></mesh></geometry></visual></link></model></sdf>")
    (model,) = Parser(plant).AddModelsFromString(sdf, "sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("board", model), RigidTransform())
    plant.Finalize()
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    color, depth = CameraConfig(width=1280, height=720, focal=CameraConfig.FovDegrees(y=40),
                                renderer_name="vtk").MakeCameras()
    w, h = spec.size
    down = RotationMatrix(np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]))  # camera z towards world -z
    X_WC = RigidTransform(down @ RotationMatrix(RollPitchYaw(0.15, -0.1, 0.3)), [w / 2, -h / 2, 0.45])
    sensor = builder.AddSystem(RgbdSensor(plant.GetBodyFrameIdOrThrow(plant.world_body().index()), X_WC, color,
                                          depth))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    rgb = sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(context)).data[:, :, :3].copy()
    found = board_pose(rgb, spec, color.core().intrinsics().intrinsic_matrix())
    truth = X_WC.inverse() @ X_QUAD_BOARD  # the quad sits at the world origin
    assert found is not None and found.corners == 24 and found.reprojection_px < 0.3
    assert 1e3 * np.linalg.norm(found.X_CB.translation() - truth.translation()) < 1.0
    assert _angle_deg(found.X_CB, truth) < 0.3


def test_picking_cli_calibrate_in_the_simulated_cell(tmp_path, capsys):
    """End to end: viewpoints, renders, detection and the solver recover the scene's own extrinsic."""
    import json

    from cli.main import main
    from picking.cell import pose_to_transform
    from picking.scenario import load_scenario

    out = tmp_path / "extrinsic.yaml"
    assert main(["calibrate", "--poses", "4", "--image-noise", "4", "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["poses"] == 4 and report["error_vs_scene_mm"] < 2.0 and report["error_vs_scene_deg"] < 0.5
    scene = tmp_path / "calibrated.yaml"
    scene.write_text("name: calibrated\n" + out.read_text())
    X = pose_to_transform(load_scenario(scene).camera.extrinsic)
    truth = pose_to_transform(load_scenario("scenes/calibration.yaml").camera.extrinsic)
    assert 1e3 * np.linalg.norm(X.translation() - truth.translation()) < 2.0
    assert main(["calibrate", "--check", "--poses", "4"]) == 0  # the scene's extrinsic is still right
    assert main(["calibrate", "--scene", "cube_center", "--poses", "4"]) == 2  # no board there
    assert "board.enabled" in capsys.readouterr().err


def test_saved_samples_solve_offline_to_the_live_answer(tmp_path, capsys):
    """--save-samples keeps the views; --from-samples solves them again without a cell: within 0.5 mm of the
    live solve (the same images, joints and intrinsics), and a file that is not samples is one line."""
    import json

    from cli.main import main

    samples = tmp_path / "samples"
    assert main(["calibrate", "--poses", "4", "--image-noise", "4", "--save-samples", str(samples), "--json"]) == 0
    live = json.loads(capsys.readouterr().out)
    assert main(["calibrate", "--from-samples", str(samples), "--json"]) == 0
    offline = json.loads(capsys.readouterr().out)
    assert offline["poses"] == live["poses"] == 4
    assert 1e3 * np.linalg.norm(np.subtract(offline["extrinsic"]["xyz"], live["extrinsic"]["xyz"])) <= 0.5
    assert offline["error_vs_scene_mm"] < 2.0
    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert main(["calibrate", "--from-samples", str(tmp_path / "junk.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert "not the samples of picking-cli calibrate --save-samples" in err and len(err.splitlines()) == 1


def test_calibrate_refuses_bad_arguments_before_the_arm_moves(tmp_path, capsys):
    """Each bad argument is one line naming it, before any view is taken or a real cell is reached (a
    hardware scene without the board, simulated image noise on a real camera); a failed write leaves no
    temporary file."""
    from cli.main import main

    (tmp_path / "folder").mkdir()
    cases = {("--methods", ","): "--methods ',': no method", ("--methods", "tsai,bogus"): "unknown bogus",
             ("--out", str(tmp_path / "folder")): "is a folder",
             ("--out", str(tmp_path / "missing" / "x.yaml")): "does not exist",
             ("--scene", "real_cell"): "field 'board.enabled' is false",
             ("--scene", "real_cell", "--image-noise", "4"): "--image-noise is for the simulated cell"}
    for argv, says in cases.items():
        assert main(["calibrate", *argv]) == 2, argv
        err = capsys.readouterr().err.strip()
        assert says in err and len(err.splitlines()) == 1, (argv, err)
    for noise in ("nan", "-5", "inf"):
        with pytest.raises(SystemExit) as e:
            main(["calibrate", "--image-noise", noise])
        assert e.value.code == 2 and "--image-noise" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]


def test_an_atomic_write_that_fails_leaves_nothing_behind(tmp_path):
    from picking import atomic

    (tmp_path / "taken").mkdir()
    with pytest.raises(IsADirectoryError):
        atomic.write_text(tmp_path / "taken", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def _canned_report(**extra):
    from pydrake.all import RigidTransform

    return {"scene": "calibration", "poses": 3, "seed": 0, "image_noise": 0.0, "method": "tsai", "per_method": {},
            "spread_mm": float("nan"), "spread_deg": float("nan"), "reprojection_px": 0.1,
            "extrinsic": {"xyz": [0.05, 0.0, 0.06], "rpy_deg": [0.0, 0.0, 90.0]}, "error_vs_scene_mm": 0.2,
            "error_vs_scene_deg": 0.01, "X_HC": RigidTransform([0.05, 0.0, 0.06]), **extra}


def test_calibrate_prints_the_estimate_before_a_write_that_fails(tmp_path, capsys, monkeypatch):
    """The estimate is printed first; an --out that cannot be written is one line (exit 1), nothing is lost;
    --json is strict JSON (NaN from a single-method spread becomes null)."""
    import json

    import picking.atomic
    import picking.calibration
    from cli.main import main

    monkeypatch.setattr(picking.calibration, "calibrate", lambda *a, **k: _canned_report())

    def refuse(path, text):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(picking.atomic, "write_text", refuse)
    assert main(["calibrate", "--out", str(tmp_path / "extrinsic.yaml")]) == 1
    out = capsys.readouterr()
    assert "camera:\n  extrinsic:" in out.out and "xyz: [0.050000, 0.000000, 0.060000]" in out.out
    assert "could not write --out" in out.err and len(out.err.strip().splitlines()) == 1
    monkeypatch.undo()
    monkeypatch.setattr(picking.calibration, "calibrate", lambda *a, **k: _canned_report())
    assert main(["calibrate", "--json"]) == 0
    report = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} in --json"))
    assert report["spread_mm"] is None and report["method"] == "tsai"
