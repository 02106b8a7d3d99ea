"""Scale-out on an existing Ray cluster: a real one-node cluster on 127.0.0.1 (`ray start --head` in a
temporary folder, stopped afterwards) that `picking-cli eval --ray-address` and `picking-cli train
--ray-address` join, their code shipped to it as a runtime environment (picking/cluster.py). The evaluation's
records equal those of local workers on the same seeds. The cluster and its clients share one random token
(Ray's token authentication, the default from Ray 2.61; older Rays ignore the variables). About 2-3 minutes
on 2 shared cores.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RECORD_KEYS_THAT_VARY = {"wall_s"}  # the rest of a record is the episode's outcome

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# The head node and every client of it: token authentication with a token made for this run.
CLUSTER_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",  # the node's address is the loopback one
               "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}


def _cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli.main", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, **CLUSTER_ENV})


@pytest.fixture(scope="module")
def ray_cluster():
    """The address of a running one-node cluster (2 CPUs) whose servers listen on 127.0.0.1 only."""
    ray = shutil.which("ray") or str(Path(sys.executable).parent / "ray")
    if not Path(ray).exists():
        pytest.skip("the ray command is missing (pip install 'ray[default]')")
    temp = tempfile.mkdtemp(prefix="rc", dir="/tmp")  # short: Ray's socket paths must stay under 108 bytes
    env = {**os.environ, **CLUSTER_ENV}
    port = _free_port()
    start = subprocess.run([ray, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                            "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats",
                            f"--temp-dir={temp}"], capture_output=True, text=True, timeout=180, env=env)
    assert start.returncode == 0, start.stdout[-2000:] + start.stderr[-2000:]
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([ray, "stop", "--force"], capture_output=True, timeout=120, env=env)
        shutil.rmtree(temp, ignore_errors=True)


def _records(result: dict) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in RECORD_KEYS_THAT_VARY} for r in result["records"]]


def test_ray_cluster_eval_gives_the_records_of_local_workers(ray_cluster):
    args = ("eval", "--policy", "heuristic", "--scene", "scenes/cube_center.yaml", "--episodes", "2",
            "--seed", "3", "--workers", "2", "--json", "--no-progress")
    on_cluster = _cli(*args, "--ray-address", ray_cluster)
    assert on_cluster.returncode == 0, on_cluster.stderr[-3000:]
    local = _cli(*args)
    assert local.returncode == 0, local.stderr[-3000:]
    a, b = json.loads(on_cluster.stdout), json.loads(local.stdout)
    assert a["ray_address"] == ray_cluster and b["ray_address"] is None
    assert _records(a) == _records(b) and len(a["records"]) == 2


def test_ray_cluster_train_runs_its_workers_there(ray_cluster, tmp_path):
    out = tmp_path / "run"
    result = _cli("train", "--scene", "scenes/cube_center.yaml", "--workers", "1", "--steps", "3", "--warmup", "1",
                  "--batch-size", "2", "--ray-address", ray_cluster, "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert summary["env_steps"] >= 3 and (out / "policy.pt").is_file()


def test_ray_cluster_address_without_a_cluster_is_one_line():
    result = _cli("eval", "--policy", "heuristic", "--scene", "scenes/cube_center.yaml", "--episodes", "1",
                  "--ray-address", f"127.0.0.1:{_free_port()}", "--no-progress", timeout=300)
    assert result.returncode == 2
    assert "cannot join a Ray cluster there" in result.stderr and result.stderr.count("\n") <= 2, result.stderr
