"""The wall census benchmark runs on one case at small sizes (checks take ~0.5 ms, an execution ~1 s) and its
counts add up."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_wall_census_counts_add_up(tmp_path):
    out_file = tmp_path / "census.json"
    out = subprocess.run([sys.executable, "benchmarks/wall_census.py", "--cases", "can_at_wall", "--samples", "200",
                          "--execute", "1", "--json", "--out", str(out_file)],
                         cwd=REPO, capture_output=True, text=True, timeout=120, check=True).stdout
    result = json.loads(out)
    assert json.loads(out_file.read_text()) == result
    assert result["samples"] == 200 and list(result["cases"]) == ["can_at_wall"]
    case = result["cases"]["can_at_wall"]
    assert case["object"]["family"] == "can" and case["object"]["touching"] == ["+y"] and case["mask_cells"] > 0
    assert set(case["primitives"]) == {"grasp", "shift"}
    for name, entry in case["primitives"].items():
        assert entry["sampled"] == 200
        assert entry["feasible"] + entry["rejected"] == entry["sampled"], name
        assert sum(entry["stages"].values()) == entry["rejected"], name
        assert sum(entry["reasons"].values()) == entry["rejected"], name
        assert entry["executed"] == len(entry["executions"]) <= min(1, entry["feasible"])
        assert entry["succeeded"] == sum(r["success"] for r in entry["executions"])
        for run in entry["executions"]:
            assert run["feasible_again"]  # the same seed gives the same heightmap, so the check passes again
