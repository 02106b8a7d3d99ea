"""The code stays clean under the committed ruff configuration (pyproject.toml, [tool.ruff])."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def test_ruff_is_clean():
    ruff = shutil.which("ruff") or shutil.which("ruff", path=str(Path(sys.executable).parent))
    if ruff is None:
        pytest.skip("ruff is not installed (pip install -e '.[test]' installs it)")
    proc = subprocess.run([ruff, "check", "--no-cache", "."], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def _import_graph(root: Path) -> dict[str, set[str]]:
    """{module: the picking modules it imports}, counting imports inside functions, not those under
    ``if TYPE_CHECKING:`` (they never run); importing a submodule imports its packages too."""
    import ast

    modules = {}
    for path in root.rglob("*.py"):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path

    def named(module: str, node, is_package: bool) -> set[str]:
        if isinstance(node, ast.Import):
            names = {a.name for a in node.names}
        else:
            base = module.split(".") if is_package else module.split(".")[:-1]
            if node.level > 1:
                base = base[:len(base) - node.level + 1]
            prefix = ".".join(base + [node.module] if node.module else base) if node.level else node.module
            names = {prefix} | {f"{prefix}.{a.name}" for a in node.names}
        found = set()
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            parts = name.split(".") if name else []
            found |= {".".join(parts[:i]) for i in range(1, len(parts) + 1)} & set(modules)
        return {m for m in found if m != module and not module.startswith(m + ".")}

    graph = {}
    for module, path in modules.items():
        tree = ast.parse(path.read_text())
        type_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                     and getattr(node.test, "id", getattr(node.test, "attr", "")) == "TYPE_CHECKING"
                     for n in ast.walk(node)}
        graph[module] = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in type_only \
                    and getattr(node, "module", None) != "__future__":
                graph[module] |= named(module, node, path.name == "__init__.py")
    return graph


def _a_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (a list of modules, the first repeated at the end), None without any."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(module: str, path: list[str]) -> list[str] | None:
        state[module] = 1
        for other in sorted(graph[module]):
            if state.get(other) == 1:
                return path[path.index(other):] + [other]
            if other not in state and (found := visit(other, [*path, other])):
                return found
        state[module] = 2
        return None

    for module in sorted(graph):
        if module not in state and (found := visit(module, [module])):
            return found
    return None


def test_picking_has_no_import_cycle():
    graph = _import_graph(Path(__file__).resolve().parents[1] / "picking")
    assert len(graph) > 50 and "picking.validation" in graph["picking.env"]  # the walk sees the house
    cycle = _a_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)
    # the check itself finds one
    assert _a_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


FILE_LINES_MAX = 450  # a file a maintainer can read in one sitting; split by responsibility beyond it


def test_no_file_in_picking_or_cli_is_over_450_lines():
    long = {str(p.relative_to(REPO)): n for p in [*REPO.joinpath("picking").rglob("*.py"),
                                                  *REPO.joinpath("cli").rglob("*.py")]
            if (n := len(p.read_text().splitlines())) > FILE_LINES_MAX}
    assert not long, f"over {FILE_LINES_MAX} lines: {long}"


def test_every_package_is_in_the_wheel():
    """pyproject.toml lists its packages by hand (cli/, scenes/ and models/ install under the project's
    name): a new package under picking/ must be listed, or the wheel would lack it."""
    import tomllib

    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(REPO).parts) for p in REPO.joinpath("picking").rglob("__init__.py")}
    assert found <= listed, f"not in pyproject.toml's packages: {sorted(found - listed)}"
    data = {"picking.models." + p.name for p in REPO.joinpath("models").iterdir() if p.is_dir()}
    assert {"picking_cli", "picking.scenes", "picking.models"} | data <= listed, sorted(data - listed)
