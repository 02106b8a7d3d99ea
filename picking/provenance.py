"""What a result names so a reader can find what made it: the policy file by its SHA-256 and the code by its
commit (evaluation, paper_tables)."""

from __future__ import annotations

import hashlib
from pathlib import Path


def policy_digest(policy_spec: str) -> str | None:
    """SHA-256 of a policy file (None for a built-in policy), so a result names the exact weights."""
    from picking.policies import resolve_policy_file

    path = resolve_policy_file(policy_spec)
    if not path.is_file():
        return None
    return hashlib.sha256(path.read_bytes()).hexdigest()


def code_version() -> str | None:
    """The checkout's commit (short), "+dirty" when tracked files differ from it; None outside a git checkout.
    The policy files are named by their own SHA-256: a freshly copied one does not make the code dirty."""
    import subprocess

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, timeout=10, check=True,
                              cwd=Path(__file__).resolve().parents[1]).stdout.strip()

    try:
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ":/", ":(exclude,top)models/policies")
        return git("rev-parse", "--short", "HEAD") + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None
