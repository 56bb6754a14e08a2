"""The layering rule: the simulator imports only geometry/grid/io/paths/checks, the neighbour
rule (coopuq.perception.neighbours, numpy and numba only) and itself."""

import ast
from pathlib import Path

import coopuq.sim

FORBIDDEN = ("coopuq.rl", "coopuq.lit", "coopuq.jobs", "coopuq.models", "coopuq.pipeline")
SIM_DIR = Path(coopuq.sim.__file__).parent


def imported_modules(tree: ast.AST, package: str) -> list[str]:
    """Absolute names of every module an `import` or `from ... import` in `tree` names."""
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the package
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            names.append(module)
            names += [f"{module}.{alias.name}" for alias in node.names]
    return names


def forbidden_imports(
    path: Path, package: str = "coopuq.sim", forbidden: tuple[str, ...] = FORBIDDEN
) -> list[str]:
    """The modules in `forbidden` (or below them) that the module at `path` of `package`
    imports, at any depth of its code."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    return [
        name
        for name in imported_modules(tree, package)
        if any(name == f or name.startswith(f + ".") for f in forbidden)
    ]


def test_sim_modules_import_nothing_above_the_simulator():
    modules = sorted(SIM_DIR.glob("*.py"))
    assert len(modules) > 10  # the walk really sees the simulator
    offenders = {p.name: bad for p in modules if (bad := forbidden_imports(p))}
    assert offenders == {}


def test_the_walk_catches_every_spelling_of_a_forbidden_import(tmp_path):
    for source in (
        "from coopuq.rl.reward import GOAL\n",
        "import coopuq.models.sogmp\n",
        "def f():\n    from coopuq.lit import module\n",
        "from coopuq import jobs\n",
        "from ..pipeline import cache\n",
    ):
        path = tmp_path / "m.py"
        path.write_text(source)
        assert forbidden_imports(path), source
    path.write_text("from coopuq.geometry import wrap_angle\nfrom coopuq.sim.events import GOAL\n")
    assert forbidden_imports(path) == []
