"""The rerun binary and its rrd tools: finding it, checking where a recording can go, verifying one."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path


def rerun_executable() -> str:
    """The ``rerun`` binary that ships with the installed rerun-sdk (the viewer and the rrd tools)."""
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).parent / "rerun"
        if binary.is_file():
            return str(binary)
    except ImportError:
        pass
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file():
        return str(beside)
    found = shutil.which("rerun")
    if found:
        return found
    raise FileNotFoundError("no rerun executable: install rerun-sdk (pip install rerun-sdk)")


def check_record_path(path: str | Path) -> None:
    """Checks that a recording can be written at ``path`` (its folder is made and a file is written and
    removed there), before anything runs. Raises ValueError naming the path."""
    import tempfile

    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: is a directory; give a file name such as {path / 'session.rrd'}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.name}.", suffix=".check"):
            pass
    except OSError as e:
        raise ValueError(f"{path}: cannot write a recording there: {e.strerror or e}") from None


def verify_recording(path: str | Path, timeout: float = 120.0) -> tuple[bool, str]:
    """(ok, message) from ``rerun rrd verify``; checks the file exists and starts like an rrd first."""
    path = Path(path)
    if not path.is_file():
        return False, f"{path}: no such file"
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic[:3] != b"RRF":
        return False, f"{path}: not a rerun recording (no RRF header)"
    result = subprocess.run([rerun_executable(), "rrd", "verify", str(path)], capture_output=True, text=True,
                            timeout=timeout)
    text = (result.stdout + result.stderr).strip()
    # A file cut right after its header verifies "without error" as 0 files: nothing in it was verified.
    verified = re.search(r"(\d+) files? verified", text)
    if result.returncode == 0 and (verified is None or int(verified.group(1)) < 1):
        return False, f"{path}: no recording data in it ({text or 'rerun rrd verify verified nothing'}); cut short?"
    return result.returncode == 0, text


def entity_paths(path: str | Path, timeout: float = 120.0) -> list[str]:
    """Entity paths in an rrd file, from ``rerun rrd stats`` ("Num chunks per entity")."""
    result = subprocess.run([rerun_executable(), "rrd", "stats", str(path)], capture_output=True, text=True,
                            timeout=timeout)
    if result.returncode != 0:
        raise RuntimeError(f"rerun rrd stats {path} failed: {result.stderr.strip()[-2000:]}")
    paths, inside = [], False
    for line in result.stdout.splitlines():
        if line.startswith("Num chunks per entity"):
            inside = True
            continue
        if inside:
            if line.startswith("---"):
                continue
            if not line.strip():
                break
            m = re.match(r"^(/\S*): \d+", line.strip())
            if m:
                paths.append(m.group(1))
            else:
                break
    return paths


def _grpc_url(address: str) -> str:
    """``host:port``, ``http://host:port`` or a full ``rerun+http://host:port/proxy`` -> the gRPC url."""
    if address.startswith("rerun"):
        return address
    address = address.removeprefix("http://").removeprefix("https://").rstrip("/")
    if ":" not in address:
        address = f"{address}:9876"
    return f"rerun+http://{address}/proxy"
