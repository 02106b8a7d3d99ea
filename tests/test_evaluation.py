"""Metrics on hand-written episode logs, and `picking-cli eval` of the heuristic on the one-cube scene."""

from __future__ import annotations

import json

import pytest

from picking.episode import ACTION_CAP, CONSECUTIVE_FAILURES
from picking.evaluation import (
    EpisodeRecord,
    action_efficiency,
    clearance,
    completion,
    grasp_success,
    metrics,
    policy_digest,
    record_from_steps,
)

G_OK = {"primitive": "grasp", "success": True}
G_FAIL = {"primitive": "grasp", "success": False}
S_MOVED = {"primitive": "shift", "success": False, "effective": True}
S_NOTHING = {"primitive": "shift", "success": False, "effective": False}


def test_record_from_steps_counts_and_completes():
    r = record_from_steps(7, 3, [G_FAIL, G_OK, S_MOVED, G_OK, G_FAIL, G_OK, G_OK])
    # the bin is empty after the 6th action: the 7th is never taken
    assert (r.seed, r.objects, r.cleared, r.actions) == (7, 3, 3, 6)
    assert (r.grasps, r.successful_grasps, r.shifts) == (5, 3, 1)
    assert r.completed and r.truncated_reason is None and r.scripted == 0
    # actions the scripted heuristic chose (a learned policy's fallbacks) are counted
    r = record_from_steps(7, 3, [G_FAIL, {**G_OK, "source": "heuristic"}, {**S_MOVED, "source": "policy"}])
    assert r.scripted == 1 and r.rejected == r.scripted_rejected == 0
    # and those validation refused, the heuristic's among them
    refused = {**S_NOTHING, "feasible": False}
    r = record_from_steps(7, 3, [{**refused, "source": "heuristic"}, {**refused, "source": "policy"}, G_OK])
    assert (r.scripted, r.rejected, r.scripted_rejected) == (1, 2, 1)


def test_ten_consecutive_failures_end_the_episode():
    # 9 failures, a moving shift (resets the run), then 10 failures: cut at the 10th, later successes ignored
    steps = [G_FAIL] * 9 + [S_MOVED] + [G_FAIL, S_NOTHING] * 5 + [G_OK, G_OK]
    r = record_from_steps(0, 2, steps)
    assert r.actions == 20 and r.cleared == 0
    assert not r.completed and r.truncated_reason == CONSECUTIVE_FAILURES
    # one success among them: the run restarts and the bin is emptied before another 10 failures
    steps = [G_FAIL] * 9 + [G_OK] + [G_FAIL] * 9 + [G_OK]
    r = record_from_steps(0, 2, steps)
    assert r.completed and r.actions == 20 and r.truncated_reason is None
    # exactly 10 failures in a row at the end of a log that would clear on action 11
    r = record_from_steps(0, 1, [G_FAIL] * 10 + [G_OK])
    assert not r.completed and r.cleared == 0 and r.actions == 10
    assert completion([r]) == 0.0


def test_action_cap_ends_the_episode():
    r = record_from_steps(0, 2, [G_OK, S_MOVED, S_MOVED, S_MOVED, G_OK], action_cap=4)
    assert r.actions == 4 and r.cleared == 1 and r.truncated_reason == ACTION_CAP and not r.completed


def test_metrics_known_answers():
    a = record_from_steps(0, 4, [G_OK, G_OK, G_OK, G_OK])  # 4 objects in 4 actions
    b = record_from_steps(1, 4, [G_FAIL, S_MOVED, G_OK, G_OK, G_OK, G_OK, G_FAIL, G_FAIL])  # 4 in 6 actions
    c = record_from_steps(2, 4, [G_OK] + [G_FAIL] * 10)  # 1 of 4, cut by the failure rule
    d = record_from_steps(3, 2, [S_NOTHING] * 10)  # no grasp attempt at all
    recs = [a, b, c, d]
    assert b.actions == 6 and b.completed
    assert clearance(recs) == pytest.approx(100 * (4 + 4 + 1 + 0) / 14)  # pooled over all objects
    assert completion(recs) == pytest.approx(50.0)
    # per-episode grasp success: 100 %, 4/5, 1/11, and 0 % for the episode without a grasp attempt
    assert grasp_success(recs) == pytest.approx(100 * (1 + 4 / 5 + 1 / 11 + 0) / 4)
    # only completed episodes: (4/4 + 4/6) / 2; c (objects/actions = 4/11) and d do not count
    assert action_efficiency(recs) == pytest.approx(100 * (1 + 4 / 6) / 2)
    m = metrics(recs)
    assert m["episodes"] == 4 and m["completed_episodes"] == 2 and m["objects"] == 14 and m["cleared"] == 9


def test_policy_digest_names_the_exact_file(tmp_path):
    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    a.write_bytes(b"weights v1")
    b.write_bytes(b"weights v2")
    assert policy_digest(str(a)) == policy_digest(str(a)) != policy_digest(str(b))
    assert len(policy_digest(str(a))) == 64
    assert policy_digest("heuristic") is None


def test_a_shipped_policy_is_found_by_name(tmp_path, monkeypatch):
    import hashlib

    from picking.policies import resolve_policy_file, shipped_policies
    from picking.scenario import MODELS_DIR

    assert {"default", "berscheid"} <= set(shipped_policies())
    shipped = MODELS_DIR / "policies" / "default.pt"
    assert resolve_policy_file("default") == shipped
    assert policy_digest("default") == hashlib.sha256(shipped.read_bytes()).hexdigest()  # the file's own digest
    monkeypatch.chdir(tmp_path)
    (tmp_path / "default").write_bytes(b"mine")  # a file of that name here comes first
    assert resolve_policy_file("default").read_bytes() == b"mine"
    assert str(resolve_policy_file("nothing_shipped")) == "nothing_shipped"  # not shipped: the path as given


def test_picking_bf16_off_means_fp32_on_any_cpu(monkeypatch):
    from picking.policies.hybrid_sac import HybridSACConfig
    from picking.policies.numerics import bf16_supported

    monkeypatch.setenv("PICKING_BF16", "off")
    assert bf16_supported() is False and HybridSACConfig().resolved_bf16() is False
    assert HybridSACConfig(use_bf16=True).resolved_bf16() is True  # a config that says so still wins


def test_metrics_edge_cases():
    assert action_efficiency([record_from_steps(0, 1, [G_FAIL] * 10)]) == 0.0  # nothing completed
    assert grasp_success([record_from_steps(0, 1, [S_NOTHING] * 10)]) == 0.0
    assert metrics([])["clearance"] == 0.0
    # a record flagged completed but cut by the failure rule does not count as complete
    bad = EpisodeRecord(0, 1, 1, 10, 10, 1, 0, True, CONSECUTIVE_FAILURES)
    assert completion([bad]) == 0.0 and action_efficiency([bad]) == 0.0
    r = EpisodeRecord.from_dict({**bad.to_dict(), "unknown": 1})
    assert r == bad


def _strip_timing(result: dict) -> dict:
    # the code's commit too: what is compared is the episodes, not when they ran
    out = {k: v for k, v in result.items() if k not in ("wall_s", "workers", "summary", "report", "code",
                                                 "resumed_episodes")}
    out["records"] = [{k: v for k, v in r.items() if k != "wall_s"} for r in result["records"]]
    return out


@pytest.fixture(scope="module")
def heuristic_cube(tmp_path_factory):
    """`picking-cli eval --policy heuristic --scene cube_center --episodes 2 --json --report DIR`."""
    from cli.main import main

    report = tmp_path_factory.mktemp("report")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["eval", "--policy", "heuristic", "--scene", "cube_center", "--episodes", "2", "--seed", "3",
                   "--workers", "1", "--json", "--no-progress", "--report", str(report)])
    assert rc == 0
    return json.loads(buf.getvalue()), report


def test_cli_eval_heuristic_cube(heuristic_cube):
    result, report = heuristic_cube
    assert result["episodes"] == 2 and len(result["records"]) == 2
    assert [r["seed"] for r in result["records"]] == [3, 4]
    assert result["scene"] == "cube_center" and result["policy"] == "heuristic" and result["seed"] == 3
    assert result["policy_sha256"] is None  # a built-in policy has no file
    assert isinstance(result["bf16"], bool)  # which precision the networks ran in on this machine
    for key in ("clearance", "completion", "grasp_success", "action_efficiency"):
        assert 0.0 <= result[key] <= 100.0
    for r in result["records"]:
        assert r["objects"] == 1 and 0 <= r["cleared"] <= 1 and r["actions"] >= 1
        assert r["successful_grasps"] <= r["grasps"] <= r["actions"]
        assert r["scripted"] == r["actions"]  # every action of the heuristic is scripted
    assert result["clearance"] > 0  # the heuristic picks a lone cube in the middle of the bin
    for name in ("report.md", "metrics.png", "episodes.png", "result.json"):
        assert (report / name).stat().st_size > 0
    assert "| Clearance |" in (report / "report.md").read_text()
    assert not list(report.glob("*.tmp*"))


def test_eval_same_seed_same_result(heuristic_cube):
    from picking.evaluation import evaluate

    first, _ = heuristic_cube
    again = evaluate("cube_center", "heuristic", episodes=2, seed=3, workers=1, progress=False)
    assert _strip_timing(again) == _strip_timing(first)
    two = evaluate("cube_center", "heuristic", episodes=2, seed=3, workers=2, progress=False)
    assert two["workers"] == 2
    assert _strip_timing(two) == _strip_timing(first)


def test_cli_eval_table_and_errors(capsys, tmp_path):
    from cli.main import main

    assert main(["eval", "--policy", str(tmp_path / "missing.pt"), "--scene", "cube_center"]) == 2
    assert "missing.pt" in capsys.readouterr().err
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a policy")
    assert main(["eval", "--policy", str(junk), "--scene", "cube_center", "--no-progress"]) == 2
    assert "junk.pt" in capsys.readouterr().err


def test_format_table():
    from picking.reports import format_table

    recs = [record_from_steps(0, 2, [G_OK, G_OK]).to_dict()]
    result = {"policy": "p", "scene": "s", "episodes": 1, "seed": 0, "workers": 1, "wall_s": 1.0,
              "clearance": 100.0, "completion": 100.0, "grasp_success": 100.0, "action_efficiency": 100.0,
              "records": recs, "summary": metrics([EpisodeRecord.from_dict(recs[0])])}
    text = format_table(result)
    assert "Clearance" in text and "bin empty" in text


def test_grasp_critics_summary_ranks_and_bins_the_executed_grasps():
    """benchmarks/grasp_critics.py: AUC of each step network against whether the grasp held, and the
    share held per band of Phi_1's probability (the band edges include the shipped floor, 0.25)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from benchmarks.grasp_critics import summarize

    grasps = [{"phi0": 1.0, "phi1": 0.1, "held": False}, {"phi0": 2.0, "phi1": 0.2, "held": False},
              {"phi0": 1.5, "phi1": 0.3, "held": True}, {"phi0": 0.5, "phi1": 0.95, "held": True}]
    s = summarize(grasps)
    assert s["auc_phi1"] == 1.0 and s["auc_phi0"] == 0.25 and s["held"] == 0.5  # Phi_0: 1 of 4 pairs
    bands = {(b["phi1_from"], b["phi1_to"]): (b["grasps"], b["held"]) for b in s["by_phi1"]}
    assert bands[(0.0, 0.25)] == (2, 0.0) and bands[(0.25, 0.5)] == (1, 1.0) and bands[(0.9, 1.0)] == (1, 1.0)
    assert bands[(0.5, 0.75)] == (0, None)
    assert s["by_source"] == {"unknown": {"grasps": 4, "held": 2, "below_floor": 2, "below_floor_held": 0}}
    grasps[0]["source"] = "sampled"  # who chose each grasp, and how many of those below the floor held
    assert summarize(grasps)["by_source"]["sampled"] == {"grasps": 1, "held": 0, "below_floor": 1,
                                                         "below_floor_held": 0}
    assert "below_floor_alternatives" not in s  # only with --alternatives
    grasps[0].update(heuristic_shift=False)  # --alternatives: nothing the heuristic could shift there
    grasps[1].update(heuristic_shift=True, phi0_prefers_shift=False, heuristic_shift_preferred=True,
                     heuristic_shift_q_rank=12)
    assert summarize(grasps)["below_floor_alternatives"] == {
        "grasps": 2, "held": 0, "heuristic_shift_feasible": 1, "phi0_prefers_heuristic_shift": 0,
        "heuristic_shift_on_preferred_pixel": 1, "heuristic_shift_pixel_in_best_8": 0,
        "heuristic_shift_q_rank_median": 12.0}


def test_actions_are_counted_by_source():
    """actions_by_source: executed and rejected actions, grasps (a refused grasp is an attempt) and grasps held,
    per record and summed over records."""
    refused = {"primitive": "grasp", "success": False, "feasible": False}
    steps = [{**G_OK, "source": "grid"}, {**refused, "source": "heuristic"}, {**S_MOVED, "source": "actor"},
             {**G_FAIL, "source": "grid"}, {**G_OK, "source": "heuristic_pose"}]
    r = record_from_steps(1, 5, steps)
    assert r.actions_by_source == {
        "actor": {"executed": 1, "rejected": 0, "grasps": 0, "grasps_held": 0},
        "grid": {"executed": 2, "rejected": 0, "grasps": 2, "grasps_held": 1},
        "heuristic": {"executed": 0, "rejected": 1, "grasps": 1, "grasps_held": 0},
        "heuristic_pose": {"executed": 1, "rejected": 0, "grasps": 1, "grasps_held": 1},
    }
    assert sum(c["executed"] + c["rejected"] for c in r.actions_by_source.values()) == r.actions
    assert sum(c["grasps"] for c in r.actions_by_source.values()) == r.grasps
    total = metrics([r, EpisodeRecord.from_dict(r.to_dict())])["actions_by_source"]
    assert total["grid"] == {"executed": 4, "rejected": 0, "grasps": 4, "grasps_held": 2}
    # the steps after the stopping rule are not counted
    cut = record_from_steps(1, 1, [{**G_OK, "source": "grid"}, {**G_OK, "source": "actor"}])
    assert list(cut.actions_by_source) == ["grid"]


def test_cli_eval_decision_settings_are_checked_before_any_episode(capsys):
    """--decisions and --set policy.FIELD=VALUE: a wrong one is a one-line error naming it, before any work."""
    from cli.main import main

    cases = ((["--policy", "heuristic", "--decisions", "networks"], "built-in policy"),
             (["--policy", "models/policies/default.pt", "--set", "policy.lr=1e-3"], "policy.lr is not a decision field"),
             (["--policy", "models/policies/default.pt", "--set", "tabu=false"], "expected policy.FIELD=VALUE"),
             (["--policy", "models/policies/berscheid.pt", "--set", "policy.heuristic_when_stuck=false"],
              "not a decision field of berscheid policies"))
    for argv, says in cases:
        assert main(["eval", *argv, "--scene", "cube_center", "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert says in err and len(err.splitlines()) == 1, err


def test_eval_resumes_a_stopped_run_from_its_file(heuristic_cube, tmp_path, capsys):
    """A run stopped after one episode goes on from its resume file: the second call plays only the seed
    it lacks, and the result is the uninterrupted run's. A file from another run is not mixed in."""
    from picking.evaluation import evaluate

    first, _ = heuristic_cube
    resume = tmp_path / "partial.json"
    evaluate("cube_center", "heuristic", episodes=1, seed=3, workers=1, progress=False, resume=resume)
    assert [r["seed"] for r in json.loads(resume.read_text())["records"]] == [3]
    resumed = evaluate("cube_center", "heuristic", episodes=2, seed=3, workers=1, progress=False, resume=resume)
    assert resumed["resumed_episodes"] == 1
    assert _strip_timing(resumed) == _strip_timing(first)
    other = evaluate("cube_center", "heuristic", episodes=1, seed=3, grasp_only=True, workers=1,
                     progress=False, resume=resume)
    assert other["resumed_episodes"] == 0 and "another run (grasp_only" in capsys.readouterr().err


def test_cli_eval_resume_file_errors_name_the_file(tmp_path, capsys):
    from cli.main import main

    junk = tmp_path / "junk.json"
    junk.write_text("not json")
    assert main(["eval", "--policy", "heuristic", "--scene", "cube_center", "--resume", str(junk), "--no-progress"]) == 2
    assert "junk.json: not one that evaluate wrote" in capsys.readouterr().err
    missing = tmp_path / "nowhere" / "partial.json"
    assert main(["eval", "--policy", "heuristic", "--scene", "cube_center", "--resume", str(missing)]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_cli_policy_writes_a_copy_that_decides_with_other_rules(tmp_path, capsys):
    """`picking-cli policy FILE --set ... --out COPY`: the same networks, the rules in its config (what eval's
    --set would decide with), its source named in the metadata; a wrong field writes nothing."""
    import hashlib

    import torch

    from cli.main import main
    from picking.policies.hybrid_sac import HybridSAC, HybridSACConfig, save_policy
    from picking.policies.registry import decision_overrides, get

    source, copy = tmp_path / "tiny.pt", tmp_path / "copy.pt"
    save_policy(source, HybridSAC(HybridSACConfig(heightmap_shape=(16, 20), batch_size=4, actor_pixels=8, seed=3,
                                                  use_bf16=False, unlikely_grasps_after="grasps")))
    argv = ["policy", str(source), "--decisions", "networks", "--set", "policy.unlikely_grasps_after=heuristic"]
    assert main([*argv, "--out", str(copy)]) == 0
    before, after = (torch.load(p, weights_only=True) for p in (source, copy))
    wanted = decision_overrides(get("hybrid_sac"), "networks", {"unlikely_grasps_after": "heuristic"}, "test")
    assert {k: after["config"][k] for k in wanted} == wanted and after["config"]["heuristic_when_stuck"] is False
    assert before["config"]["unlikely_grasps_after"] == "grasps"  # the source is untouched
    assert all(torch.equal(before["networks"][k], after["networks"][k]) for k in before["networks"])
    assert after["metadata"]["decisions_from"] == {"file": "tiny.pt", "set": wanted,
                                                   "sha256": hashlib.sha256(source.read_bytes()).hexdigest()}
    capsys.readouterr()
    assert main(["policy", str(copy)]) == 0  # shown: its rules as they now are
    shown = json.loads(capsys.readouterr().out)
    assert shown["decision_rules"]["unlikely_grasps_after"] == "heuristic" and shown["algorithm"] == "hybrid_sac"
    bad = tmp_path / "bad.pt"
    assert main(["policy", str(source), "--set", "policy.lr=1e-3", "--out", str(bad)]) == 2
    assert "policy.lr is not a decision field" in capsys.readouterr().err and not bad.exists()
    assert main(["policy", str(source), "--set", "policy.grasp_success_floor=2", "--out", str(bad)]) == 2
    assert "grasp_success_floor" in capsys.readouterr().err and not bad.exists()
