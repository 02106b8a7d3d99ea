"""The scene format: every shipped scene loads; each kind of bad file gives an error naming file and field."""

from __future__ import annotations

from pathlib import Path

import pytest

from picking.scenario import SCENES_DIR, load_scenario
from picking.typed_yaml import ConfigError


@pytest.mark.parametrize("path", sorted(SCENES_DIR.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_scenes_load(path: Path):
    scenario = load_scenario(path)
    assert scenario.source == str(path)


def test_bare_name_means_scenes_folder():
    assert load_scenario("random").source == str(SCENES_DIR / "random.yaml")


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, field, allowed", [
    ("objects:\n  cont: [1, 2]\n", "objects.cont", "allowed fields"),
    ("objects:\n  count: [1, 12]\n", "objects.count[1]", "allowed [1, 10]"),
    ("objects:\n  count: three\n", "objects.count", "expected a list"),
    ("objects:\n  count: [2, 1]\n", "objects.count", "above max"),
    ("physics:\n  time_step: 0.5\n", "physics.time_step", "allowed [0.0005, 0.01]"),
    ("physics:\n  time_step: fast\n", "physics.time_step", "expected a number"),
    ("physics:\n  discrete_contact_approximation: tamsi\n", "physics.discrete_contact_approximation", "sap"),
    ("objects:\n  families: [cube, banana]\n", "objects.families[1]", "choose one of"),
    ("camera:\n  extrinsic:\n    xyz: [0, 0]\n", "camera.extrinsic.xyz", "exactly 3"),
    ("objects:\n  placement: listed\n", "objects.listed", "no objects are listed"),
    ("objects:\n  placement: listed\n  listed:\n    - {family: cube, size: [0.2]}\n", "size", "allowed [0.03, 0.05]"),
    ("hand:\n  grasp_force: true\n", "hand.grasp_force", "expected a number"),
    ("hardware:\n  control_mode: torque\n", "hardware.control_mode", "position, impedance"),
    ("hardware:\n  status_timeout: 5\n", "hardware.status_timeout", "allowed [0.002, 1.0]"),
    ("hardware:\n  joint_torque_limits: [87, 87]\n", "hardware.joint_torque_limits", "exactly 7"),
    ("hardware:\n  max_speed: 3\n", "hardware.max_speed", "allowed [0.01, 1.7]"),
    ("hardware:\n  workspace: {low: [0, 0, 1], high: [1, 1, 0.5]}\n", "hardware.workspace", "must be below high"),
    ("hardware:\n  channels: {arm_status: PANDA_COMMAND}\n", "hardware.channels", "four distinct"),
    ("hardware:\n  camera: {fps: 25}\n", "hardware.camera.fps", "6, 15, 30, 60, 90"),
    ("camera:\n  width: 500\nhardware: {}\n", "camera.width", "424x240"),
    ("hardware:\n  lcm: memq://\n", "hardware.lcm", "allowed fields"),
])
def test_bad_scene_names_file_field_and_allowed(tmp_path, text, field, allowed):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    message = str(err.value)
    assert str(path) in message and field in message and allowed in message, message


def test_not_a_mapping_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_scenario(_write(tmp_path, "- 1\n- 2\n"))
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_scenario(_write(tmp_path, "objects: [\n"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_scenario(tmp_path / "missing.yaml")


def test_scene_format_docs_list_every_field():
    from picking.scenario import Scenario
    from picking.typed_yaml import describe_fields

    docs = (SCENES_DIR / "README.md").read_text()
    missing = [line for line in describe_fields(Scenario) if line not in docs]
    assert not missing, f"scenes/README.md is out of date; regenerate it. Missing: {missing[:3]}"
