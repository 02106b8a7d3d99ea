"""Bad inputs and faults give one-line errors, early, and never damage earlier output (issue 18's sweep).

Each test is small: none runs an episode; the SIGTERM test starts one session and stops it at once.
Read-only places are made with a regular file where a folder should be (the tests may run as root,
whom permission bits do not stop).
"""

from __future__ import annotations

import copy
import json
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CUBE = "scenes/cube_center.yaml"


def _one_line(text: str) -> str:
    lines = [line for line in text.strip().splitlines() if line.strip()]
    assert len(lines) == 1, text
    assert "Traceback" not in text, text
    return lines[0]


def _blocked_dir(tmp_path: Path) -> Path:
    """A folder that cannot be made: its parent is a regular file."""
    blocker = tmp_path / "blocker"
    blocker.write_text("a file, not a folder")
    return blocker / "out"


# ---------------------------------------------------------------------- scene files (item 5, 8)
def _scene(tmp_path: Path, data: bytes | str, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


@pytest.mark.parametrize("text, field", [
    ("settle:\n  max_time: .nan\n", "settle.max_time"),
    ("settle:\n  max_time: .inf\n", "settle.max_time"),
    ("physics:\n  time_step: -.inf\n", "physics.time_step"),
    ("objects:\n  drop_height: [.nan, 0.1]\n", "objects.drop_height[0]"),
    ("camera:\n  extrinsic:\n    xyz: [0, .NaN, 0]\n", "camera.extrinsic.xyz[1]"),
    ("hand:\n  grasp_force: 1.0e+400\n", "hand.grasp_force"),
    ("objects:\n  placement: listed\n  listed:\n    - {family: cube, size: [.nan]}\n", "objects.listed[0].size[0]"),
])
def test_non_finite_scene_values_are_rejected(tmp_path, text, field):
    from picking.scenario import load_scenario
    from picking.typed_yaml import ConfigError

    path = _scene(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    message = str(err.value)
    assert str(path) in message and f"'{field}'" in message and "allowed [" in message, message


def test_a_number_beyond_any_float_is_out_of_range(tmp_path):
    from picking.scenario import load_scenario
    from picking.typed_yaml import ConfigError

    path = _scene(tmp_path, "settle:\n  max_time: " + "9" * 400 + "\n")
    with pytest.raises(ConfigError, match=r"settle\.max_time.*out of range; allowed \[0\.1, 10\.0\]"):
        load_scenario(path)
    path = _scene(tmp_path, "settle:\n  max_time: " + "9" * 5000 + "\n")  # beyond Python's int parsing
    with pytest.raises(ConfigError, match=re.escape("bad.yaml")):
        load_scenario(path)


@pytest.mark.parametrize("data, expected", [
    ("name: caf\xe9\n".encode("latin-1"), "not UTF-8 text (byte 0xe9 at offset 9)"),
    ("name: " + "[" * 5000 + "]" * 5000 + "\n", "nested more than"),
    ("name: !!python/object/apply:os.system [echo hi]\n", "YAML tags"),
    ("name: !!str random\n", "YAML tags"),
    ("name: !custom x\n", "YAML tags"),
    ("a: &a x\nname: *a\n", "YAML anchors"),
    ("settle: {max_time: 1}\nsettle2: *nowhere\n", "YAML aliases"),
    ("1: 2\nname: x\n", "unknown field '1'"),
])
def test_malformed_scene_files_give_one_line_errors(tmp_path, data, expected):
    from picking.scenario import load_scenario
    from picking.typed_yaml import ConfigError

    path = _scene(tmp_path, data)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    message = str(err.value)
    assert message.startswith(str(path)) and expected in message and "\n" not in message, message


def test_alias_bomb_is_refused_and_messages_stay_short(tmp_path):
    from picking.scenario import load_scenario
    from picking.typed_yaml import VALUE_MAX, ConfigError, build, show

    # the classic bomb (9^9 strings once expanded) in a typed field
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 9):
        lines.append(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]")
    lines.append("name: *a8")
    path = _scene(tmp_path, "\n".join(lines) + "\n")
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="anchors") as err:
        load_scenario(path)
    assert time.perf_counter() - t0 < 5.0 and len(str(err.value)) < 300

    # whatever a value is, a message shows at most about VALUE_MAX characters of it
    nested: list = ["lol"] * 9
    for _ in range(8):
        nested = [nested] * 9  # shared, as YAML aliases would build it: 9^9 strings when printed whole
    from picking.scenario import Scenario

    with pytest.raises(ConfigError) as err:
        build(Scenario, {"name": nested}, "x.yaml")
    assert len(str(err.value)) < 2 * VALUE_MAX and "field 'name'" in str(err.value)
    assert len(show("x" * 10_000)) <= VALUE_MAX and len(show(10 ** 3000)) < 60


def test_shipped_scenes_use_no_yaml_anchors():
    """The loader refuses anchors and aliases; no shipped scene needs them."""
    from picking.scenario import SCENES_DIR, load_scenario

    for path in sorted(SCENES_DIR.glob("*.yaml")):
        load_scenario(path)


def test_unknown_scene_lists_the_scenes():
    from picking.scenario import load_scenario, scene_names
    from picking.typed_yaml import ConfigError

    assert {"random", "cube_center", "train"} <= set(scene_names())
    with pytest.raises(ConfigError) as err:
        load_scenario("rnadom")
    message = str(err.value)
    assert "unknown scene 'rnadom'" in message and all(name in message for name in scene_names()), message


def test_cli_prints_scene_errors_in_one_line(tmp_path, capsys):
    from cli.main import main

    path = _scene(tmp_path, "settle:\n  max_time: .nan\n")
    assert main(["scene", "--scene", str(path), "--out", str(tmp_path / "out")]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "settle.max_time" in line and str(path) in line


# ---------------------------------------------------------------------- policy files (item 6)
@pytest.fixture(scope="module")
def policy_files(tmp_path_factory):
    """Small valid hybrid SAC and Berscheid policy files and broken variants of each: {name: path}."""
    import torch

    from picking.policies.berscheid import BerscheidConfig, BerscheidLearner
    from picking.policies.hybrid_sac import HybridSAC, HybridSACConfig, save_policy

    d = tmp_path_factory.mktemp("policies")
    save_policy(d / "hybrid.pt", HybridSAC(HybridSACConfig(heightmap_shape=(16, 20), batch_size=4, actor_pixels=8,
                                                           seed=3, use_bf16=False)))
    BerscheidLearner(BerscheidConfig(channels=(8, 8, 16), batch_size=4, min_grasps=4, min_shifts=2, use_bf16=False),
                     None, seed=0).export_policy(d / "berscheid.pt")
    hybrid = torch.load(d / "hybrid.pt", weights_only=True)
    berscheid = torch.load(d / "berscheid.pt", weights_only=True)
    first = next(iter(hybrid["networks"]))

    def poisoned(t, value):
        t = t.clone(memory_format=torch.contiguous_format)
        t.view(-1)[0] = value
        return t

    edits = {
        "h_shape": (hybrid, lambda c: c["networks"].__setitem__(first, torch.zeros(3, 3))),
        "h_missing_tensor": (hybrid, lambda c: c["networks"].pop(first)),
        "h_no_config": (hybrid, lambda c: c.pop("config")),
        "h_nan": (hybrid, lambda c: c["networks"].__setitem__(first, poisoned(c["networks"][first], float("nan")))),
        "h_inf_setting": (hybrid, lambda c: c["config"].__setitem__("rgb_std", float("inf"))),
        "h_bad_setting": (hybrid, lambda c: c["config"].__setitem__("lr", "fast")),
        # decision fields out of their declared range or type (the rule declared with the field)
        "h_failures_negative": (hybrid, lambda c: c["config"].__setitem__("heuristic_after_failures", -1)),
        "h_failures_text": (hybrid, lambda c: c["config"].__setitem__("heuristic_after_failures", "bogus")),
        "h_floor_text": (hybrid, lambda c: c["config"].__setitem__("grasp_success_floor", "high")),
        "h_tabu_text": (hybrid, lambda c: c["config"].__setitem__("tabu", "yes")),
        "h_margin_negative": (hybrid, lambda c: c["config"].__setitem__("object_margin_cells", -3)),
        "b_stuck_negative": (berscheid, lambda c: c["config"].__setitem__("stuck_exact_checks", -1)),
        "b_shape": (berscheid, lambda c: c["networks"]["grasp"].__setitem__("enc1.0.weight", torch.zeros(2))),
        "b_no_shift": (berscheid, lambda c: c["networks"].pop("shift")),
        "b_inf": (berscheid, lambda c: c["networks"]["grasp"].__setitem__(
            "enc1.0.weight", poisoned(c["networks"]["grasp"]["enc1.0.weight"], float("inf")))),
        "b_version": (berscheid, lambda c: c.__setitem__("version", 99)),
        "b_version_text": (berscheid, lambda c: c.__setitem__("version", "one")),
    }
    files = {"hybrid": d / "hybrid.pt", "berscheid": d / "berscheid.pt"}
    for name, (base, edit) in edits.items():
        checkpoint = copy.deepcopy(base)
        edit(checkpoint)
        torch.save(checkpoint, d / f"{name}.pt")
        files[name] = d / f"{name}.pt"
    (d / "junk.pt").write_bytes(b"\x00 not a torch file")
    files["junk"] = d / "junk.pt"
    return files


BROKEN = {
    "h_shape": "size mismatch", "h_missing_tensor": "Missing key", "h_no_config": "'config'",
    "h_nan": "non-finite", "h_inf_setting": "non-finite values in config.rgb_std", "h_bad_setting": "",
    "b_shape": "size mismatch", "b_no_shift": "'shift'", "b_inf": "non-finite", "b_version": "version 99",
    "b_version_text": "version", "junk": "torch.load failed",
    "h_failures_negative": "'heuristic_after_failures': -1 is out of range; allowed [0, 1000]",
    "h_failures_text": "'heuristic_after_failures': expected an integer", "h_floor_text": "'grasp_success_floor'",
    "h_tabu_text": "'tabu': expected true or false", "h_margin_negative": "'object_margin_cells': -3 is out of range",
    "b_stuck_negative": "'stuck_exact_checks': -1 is out of range",
}


def test_every_policy_loader_names_the_file_and_the_problem(policy_files):
    from picking.policies import check_policy
    from picking.policies.berscheid import load_berscheid_policy
    from picking.policies.hybrid_sac import load_policy
    from picking.policies.loading import PolicyFileError
    from picking.typed_yaml import ConfigError

    assert issubclass(PolicyFileError, ConfigError) and issubclass(PolicyFileError, ValueError)
    check_policy(policy_files["hybrid"])
    check_policy(policy_files["berscheid"])
    for name, expected in BROKEN.items():
        path = policy_files[name]
        loaders = [check_policy]
        if name.startswith("h_"):
            loaders.append(load_policy)
        if name.startswith("b_"):
            loaders.append(lambda p: load_berscheid_policy(p, None))
        for load in loaders:
            with pytest.raises(PolicyFileError) as err:
                load(path)
            message = str(err.value)
            assert message.startswith(str(path)) and expected in message and "\n" not in message, (name, message)
            assert len(message) < 600, message


def test_missing_policy_file_is_both_file_not_found_and_a_config_error(tmp_path):
    from picking.policies import check_policy
    from picking.policies.loading import PolicyFileError

    with pytest.raises(FileNotFoundError) as err:
        check_policy(tmp_path / "nope.pt")
    assert isinstance(err.value, PolicyFileError) and "nope.pt" in str(err.value)


# ---------------------------------------------------------------------- picking-cli eval (items 1, 4, 7)
@pytest.mark.timeout(120)
def test_eval_with_workers_checks_its_inputs_first(policy_files, tmp_path, capsys):
    from cli.main import main

    base = ["eval", "--workers", "2", "--episodes", "2", "--no-progress"]
    assert main(base + ["--scene", "nosuch", "--policy", "heuristic"]) == 2
    assert "unknown scene 'nosuch'" in _one_line(capsys.readouterr().err)
    for policy in (str(tmp_path / "missing.pt"), "heurstic", str(policy_files["junk"]), str(policy_files["h_nan"])):
        assert main(base + ["--scene", "cube_center", "--policy", policy]) == 2
        assert policy in _one_line(capsys.readouterr().err)


@pytest.mark.timeout(120)
def test_a_worker_that_cannot_start_fails_the_whole_run():
    """Past the checks in the parent (here: skipped), a worker's failure ends the run instead of the pool
    restarting the worker forever."""
    from picking.evaluation import EvaluationError, _run_in_workers

    t0 = time.perf_counter()
    with pytest.raises(EvaluationError, match="a worker could not start: unknown scene 'nosuch'"):
        _run_in_workers([(0, False), (1, False), (2, False)], 2, ("nosuch", "heuristic", 0, 1), lambda r: None)
    assert time.perf_counter() - t0 < 60


def test_eval_seed_must_not_be_negative(capsys):
    from cli.main import main

    for command in (["eval", "--policy", "heuristic"], ["run"], ["scene"]):
        with pytest.raises(SystemExit) as err:
            main(command + ["--seed", "-1"])
        assert err.value.code == 2
        assert "argument --seed: must be 0 or more" in capsys.readouterr().err


def test_eval_report_location_is_checked_before_the_episodes(tmp_path, capsys, monkeypatch):
    import picking.evaluation as evaluation
    from cli.main import main

    monkeypatch.setattr(evaluation, "evaluate", lambda *a, **k: pytest.fail("episodes ran"))
    report = _blocked_dir(tmp_path)
    assert main(["eval", "--policy", "heuristic", "--scene", "cube_center", "--report", str(report)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(report) in line and "cannot write" in line


def test_eval_prints_results_before_writing_the_report(tmp_path, capsys, monkeypatch):
    import picking.evaluation as evaluation
    import picking.reports as reports
    from cli.main import main

    fake = {"policy": "heuristic", "scene": "cube_center", "episodes": 1, "seed": 0, "workers": 1, "wall_s": 1.0,
            "clearance": 100.0, "completion": 100.0, "grasp_success": 100.0, "action_efficiency": 100.0,
            "records": [], "summary": {"mean_wall_s": 1.0}}

    def fail_to_write(result, directory):
        raise PermissionError(13, "Permission denied", str(Path(directory) / "metrics.png"))

    monkeypatch.setattr(evaluation, "evaluate", lambda *a, **k: dict(fake))
    monkeypatch.setattr(reports, "write_report", fail_to_write)
    report = tmp_path / "report"
    assert main(["eval", "--policy", "heuristic", "--report", str(report), "--json"]) == 1
    captured = capsys.readouterr()
    shown = json.loads(captured.out)
    assert shown["clearance"] == 100.0 and shown["report"][-1] == str(report / "result.json")
    assert "Permission denied" in _one_line(captured.err)


# ---------------------------------------------------------------------- picking-cli run (items 2, 3, 6, 7)
@pytest.mark.timeout(120)
def test_failed_run_keeps_the_previous_recording(policy_files, tmp_path, capsys):
    from cli.main import main

    record = tmp_path / "session.rrd"
    record.write_bytes(b"RRF2 an earlier, good recording")
    for policy in (str(tmp_path / "missing.pt"), str(policy_files["junk"]), str(policy_files["b_shape"])):
        assert main(["run", "--scene", CUBE, "--policy", policy, "--record", str(record), "--teleport"]) == 2
        assert policy in _one_line(capsys.readouterr().err)
        assert record.read_bytes() == b"RRF2 an earlier, good recording"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["session.rrd"]  # no stub, no .part


def test_run_record_into_an_unwritable_place(tmp_path, capsys):
    from cli.main import main

    record = _blocked_dir(tmp_path) / "session.rrd"
    assert main(["run", "--scene", CUBE, "--policy", "heuristic", "--record", str(record)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(record) in line and "cannot write" in line


def test_discarded_recorder_leaves_the_old_file(tmp_path):
    from picking.recording import SessionRecorder

    path = tmp_path / "r.rrd"
    path.write_bytes(b"old")
    SessionRecorder(path).discard()
    assert path.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd"]


@pytest.mark.timeout(120)
def test_sigterm_finishes_the_recording(tmp_path):
    from picking.recording import verify_recording

    record = tmp_path / "session.rrd"
    process = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "run", "--scene", CUBE, "--policy", "heuristic", "--teleport",
         "--record", str(record)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in process.stdout:
            if line.startswith("session:"):  # the session has begun
                process.send_signal(signal.SIGTERM)
                break
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 143, err[-3000:]
    assert "interrupted (SIGTERM)" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["session.rrd"]  # no hidden .part left
    ok, message = verify_recording(record)
    assert ok, message


# ---------------------------------------------------------------------- picking-cli view (item 7)
@pytest.mark.timeout(60)
def test_view_web_says_which_port_is_taken(tmp_path, capsys):
    from cli.main import main

    recording = tmp_path / "r.rrd"
    recording.write_bytes(b"RRF2")
    with socket.socket() as busy, socket.socket() as free:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        free.bind(("127.0.0.1", 0))
        taken, other = busy.getsockname()[1], free.getsockname()[1]
        free.close()
        for option in ("--web-port", "--grpc-port"):
            ports = {"--web-port": other, "--grpc-port": other, option: taken}
            assert main(["view", "--web", "--no-verify", "--web-port", str(ports["--web-port"]), "--grpc-port",
                         str(ports["--grpc-port"]), str(recording)]) == 2
            captured = capsys.readouterr()
            assert "web viewer:" not in captured.out
            line = _one_line(captured.err)
            assert f"port {taken}" in line and option in line, line


def test_scene_out_into_an_unwritable_place(tmp_path, capsys):
    from cli.main import main

    out = _blocked_dir(tmp_path)
    assert main(["scene", "--scene", CUBE, "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(out) in line and "cannot write" in line


def test_soak_benchmark_reports_memory_growth(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "soak.json"
    proc = subprocess.run([sys.executable, "benchmarks/soak.py", "--scene", "cube_center", "--episodes", "2",
                           "--every", "1", "--out", str(out)], cwd=Path(__file__).resolve().parent.parent,
                          capture_output=True, text=True, timeout=180)
    result = json.loads(out.read_text())
    assert proc.returncode == (0 if result["passed"] else 1)
    assert result["episodes"] == 2 and [s["episode"] for s in result["samples"]] == [1, 2]
    assert result["rss_start_mib"] > 100 and result["rss_end_mib"] > 100  # a real simulator in this process
    assert result["growth_percent"] == round(100 * (result["rss_end_mib"] - result["rss_start_mib"])
                                             / result["rss_start_mib"], 2)


def test_the_registry_is_the_one_table_of_algorithms():
    from cli.train import add_arguments
    from picking.policies import registry
    from picking.policies.berscheid import POLICY_FORMAT as BERSCHEID_FORMAT
    from picking.policies.hybrid_sac import POLICY_FORMAT as HYBRID_FORMAT

    assert registry.policy_formats() == (HYBRID_FORMAT, BERSCHEID_FORMAT)
    for name, algorithm in registry.ALGORITHMS.items():
        assert registry.by_format(algorithm.files()[0]) is algorithm and registry.get(name) is algorithm
    with pytest.raises(ValueError, match="choose one of hybrid_sac, berscheid"):
        registry.get("dqn")
    import argparse

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    (algo,) = [a for a in parser._actions if a.dest == "algo"]
    assert tuple(algo.choices) == tuple(registry.ALGORITHMS)


def test_train_set_checks_every_field_by_its_declared_range(tmp_path, capsys):
    """train --set and --config: a value out of the field's declared range or of the wrong type is one line naming
    the field and what is allowed, before anything starts (decision fields and the run's own fields alike)."""
    from cli.main import main

    cases = {"policy.grasp_success_floor=2.0": "policy.grasp_success_floor': 2.0 is out of range; allowed [0.0, 1.0]",
             "policy.unlikely_grasps_after=bogus": "choose one of heuristic, grasps, shifts, near_shifts",
             "policy.heuristic_after_failures=-1": "policy.heuristic_after_failures': -1 is out of range",
             "batch_size=-3": "'batch_size': -3 is out of range", "batch_size=0": "'batch_size': 0 is out of range",
             "steps_per_round=0": "'steps_per_round': 0 is out of range", "heuristic_noise=5": "'heuristic_noise'",
             "updates_per_step=-1": "'updates_per_step'", "warmup_steps=-5": "'warmup_steps'"}
    for item, says in cases.items():
        assert main(["train", "--out", str(tmp_path / "run"), "--set", item, "--print-config"]) == 2, item
        err = capsys.readouterr().err.strip()
        assert says in err and len(err.splitlines()) == 1, (item, err)
    assert not (tmp_path / "run").exists()


# ---------------------------------------------------------------------- picking-cli collect
def test_collect_refuses_an_out_that_is_a_file(tmp_path, capsys):
    from cli.main import main

    target = tmp_path / "dataset"
    target.write_text("not a folder")
    assert main(["collect", "--out", str(target), "--scene", CUBE, "--steps", "2"]) == 2
    assert "is a file" in _one_line(capsys.readouterr().err)


def _signal_once_workers_run(command: list[str], signum: int, **popen) -> tuple[int, str, list]:
    """Starts `picking-cli COMMAND...`, waits for its two worker processes, sends ``signum`` a few seconds
    later and returns its exit status, its stderr and the workers it had."""
    import psutil

    process = subprocess.Popen([sys.executable, "-m", "cli.main", *command], cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, **popen)
    try:
        parent = psutil.Process(process.pid)
        deadline = time.monotonic() + 120
        while len(parent.children(recursive=True)) < 2 and time.monotonic() < deadline:
            time.sleep(0.5)
        children = parent.children(recursive=True)
        assert len(children) >= 2, "the workers never started"
        time.sleep(3)  # the workers are building their cells or playing
        process.send_signal(signum)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    return process.returncode, err, children


@pytest.mark.timeout(240)
@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_stops_collect_and_every_worker(tmp_path, signum, code):
    """SIGTERM or Ctrl-C to `picking-cli collect`: it exits with one line, no worker keeps playing, and no
    chunk of the dataset appears after it has exited."""
    import psutil

    out = tmp_path / "dataset"
    # As from a shell: Ctrl-C's default disposition, whatever an earlier test left in this process (an
    # ignored SIGINT is inherited across exec, and Python then never raises KeyboardInterrupt).
    returncode, err, children = _signal_once_workers_run(
        ["collect", "--out", str(out), "--scene", CUBE, "--steps", "400", "--workers", "2"], signum,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert returncode == code, err[-3000:]
    assert "interrupted" in err and "Traceback" not in err, err[-3000:]
    _, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, f"still running after the command ended: {alive}"
    time.sleep(2)
    assert not list(out.glob("part-*")), sorted(p.name for p in out.iterdir())


@pytest.mark.timeout(240)
def test_sigterm_stops_eval_and_every_worker(tmp_path):
    """SIGTERM to `picking-cli eval --workers 2` (kill, a scheduler's stop): it exits 143 with one line, and its
    workers end with it instead of playing on."""
    import psutil

    returncode, err, children = _signal_once_workers_run(
        ["eval", "--policy", "heuristic", "--scene", CUBE, "--episodes", "40", "--workers", "2",
         "--resume", str(tmp_path / "partial.json")], signal.SIGTERM)
    assert returncode == 143, err[-3000:]
    assert "interrupted" in err and "Traceback" not in err, err[-3000:]
    _, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, f"still running after the command ended: {alive}"


def test_view_refuses_a_recording_cut_after_its_header(tmp_path, capsys):
    """`rerun rrd verify` says "0 files verified without error" (exit 0) of a file cut after its first bytes;
    that is no recording."""
    import rerun as rr

    from cli.main import main
    from picking.recording import verify_recording

    good = tmp_path / "good.rrd"
    stream = rr.RecordingStream("picking-test")
    stream.save(str(good))
    for i in range(20):
        stream.log("x", rr.Scalars(float(i)))
    stream.flush(timeout_sec=30.0)
    stream.disconnect()  # closes the file sink, which finishes writing on its own thread
    del stream
    deadline = time.monotonic() + 30
    while not verify_recording(good)[0] and time.monotonic() < deadline:
        time.sleep(0.2)
    assert verify_recording(good)[0]
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(good.read_bytes()[:64])
    ok, message = verify_recording(cut)
    assert not ok and "cut short" in message
    assert main(["view", str(cut), "--web"]) != 0
    assert str(cut) in _one_line(capsys.readouterr().err)


def test_run_reference_that_needs_pickle_names_the_file(tmp_path, capsys):
    import numpy as np

    from cli.main import main

    bad = tmp_path / "reference.npy"
    np.save(bad, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    assert main(["run", "--scene", "real_cell", "--dry-run", "--reference", str(bad),
                 "--record", str(tmp_path / "session.rrd")]) != 0
    line = _one_line(capsys.readouterr().err)
    assert str(bad) in line and "--reference" in line


def test_critic_fit_on_a_truncated_dataset_is_one_line(tmp_path):
    bad = tmp_path / "replay.npz"
    bad.write_bytes(b"PK\x03\x04 truncated")
    result = subprocess.run([sys.executable, "benchmarks/critic_fit.py", "--replay", str(bad)], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert str(bad) in _one_line(result.stderr)


def test_view_without_a_display_points_to_the_browser(tmp_path, capsys, monkeypatch):
    from cli.main import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    recording = tmp_path / "r.rrd"
    recording.write_bytes(b"RRF2 not checked")
    assert main(["view", str(recording), "--no-verify"]) == 2
    assert "--web" in _one_line(capsys.readouterr().err)


def test_a_wrong_argument_is_one_line_without_the_usage_block(capsys):
    from cli.main import main

    with pytest.raises(SystemExit) as e:
        main(["eval", "--policy", "heuristic", "--episodes", "0"])
    assert e.value.code == 2
    line = _one_line(capsys.readouterr().err)
    assert "--episodes" in line and "at least 1" in line and "usage:" not in line
