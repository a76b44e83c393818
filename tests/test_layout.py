"""The house's layout, read from the code's own imports and definitions.

Subpackages stand on floors: a module imports only from its own floor or below, no two
modules import each other (even through others), ``optimizers`` never imports
``posture_gym``, an import inside a function only defers a heavy optional dependency,
and no function outside the compiled kernels is longer than 80 lines.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("posture_gym", "optimizers")

# bottom up: a module may import from its own layer and the layers before it
LAYERS = (
    ("optimizers",),
    (
        "posture_gym.kernels",
        "posture_gym._checks",
        "posture_gym._version",
        "posture_gym._deprecation",
        "posture_gym._signals",
        "posture_gym.cluster",
    ),
    ("posture_gym.model", "posture_gym.push"),
    ("posture_gym.task", "posture_gym.trajectory"),
    ("posture_gym.objectives",),
    ("posture_gym.control",),
    ("posture_gym.twin",),
    ("posture_gym.envs",),
    ("posture_gym.tuning",),
    ("posture_gym.rl",),
    ("posture_gym.experiments",),
    ("posture_gym.cli",),
)
DEPRECATED = ("cost", "discretisation", "env", "ilqr", "policy", "problem", "scenarios", "scoring")
"""The modules of posture-gym 0.1 kept for one release as thin re-exports that warn."""
DEFERRED = (
    "mujoco",
    "torch",
    "stable_baselines3",
    "dask",
    "distributed",
    "mo_gymnasium",
    "sphinx",  # the docs extra (posture-gym docs)
    "crocoddyl",
    "pinocchio",
    "posture_gym.rl",
    "posture_gym.cluster.worker_plugin",
    "matplotlib.pyplot",  # only for render_mode="human": it picks a GUI backend when imported
    "scipy.stats",  # 0.4 s to import, for one test statistic and one sampler
)
"""What an import inside a function may defer: heavy or optional dependencies."""
MAX_FUNCTION_LINES = 80


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, ast.Module]:
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            found[module_name(path)] = ast.parse(path.read_text(), str(path))
    return found


MODULES = modules()


def imports(tree: ast.AST) -> list[str]:
    """Every module of ours that ``tree`` imports (a name imported from a package counts as
    its module when it is one)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            out += [
                f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES else node.module
                for a in node.names
            ]
    return [name for name in out if name.split(".")[0] in PACKAGES]


def owner(name: str) -> str:
    """The known module an imported name belongs to (``a.b.c`` -> ``a.b`` if ``c`` is a name)."""
    while name not in MODULES and "." in name:
        name = name.rsplit(".", 1)[0]
    return name


def layer(name: str) -> int:
    for i, prefixes in enumerate(LAYERS):
        if any(name == p or name.startswith(p + ".") for p in prefixes):
            return i
    return len(LAYERS)  # posture_gym/__init__.py and the deprecated modules: the top


def graph() -> dict[str, set[str]]:
    """Module -> the modules it imports (a package's face counts as the package)."""
    return {name: {owner(m) for m in imports(tree)} - {name} for name, tree in MODULES.items()}


def _packages() -> set[str]:
    return {module_name(p) for pkg in PACKAGES for p in (ROOT / pkg).rglob("__init__.py")}


def is_face(name: str) -> bool:
    """A package's ``__init__`` that only re-exports its own modules (no definitions)."""
    tree = MODULES[name]
    return name in _packages() and not any(
        isinstance(node, (ast.FunctionDef, ast.ClassDef)) for node in tree.body
    )


def test_optimizers_never_imports_posture_gym():
    for name, tree in MODULES.items():
        if name.split(".")[0] == "optimizers":
            assert not [m for m in imports(tree) if m.startswith("posture_gym")], name


def test_no_module_imports_from_a_higher_floor():
    upward = []
    for name, targets in graph().items():
        if is_face(name) or (name.rsplit(".", 1)[-1] in DEPRECATED and name.count(".") == 1):
            continue
        upward += [f"{name} -> {t}" for t in targets if layer(t) > layer(name)]
    assert not upward


def test_no_import_circle():
    edges = {k: {t for t in v if not is_face(t)} for k, v in graph().items() if not is_face(k)}
    # Tarjan's strongly connected components
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in edges:
        if v not in index:
            visit(v)
    assert not circles


def test_imports_inside_functions_only_defer_heavy_optional_dependencies():
    hidden = []
    for name, tree in MODULES.items():
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    names = [
                        a.name if isinstance(node, ast.Import) else f"{node.module}.{a.name}"
                        for a in node.names
                    ]
                    for imported in names:
                        if not any(imported == d or imported.startswith(d + ".") for d in DEFERRED):
                            hidden.append(f"{name}.{fn.name}: {imported}")
    assert not hidden


@pytest.mark.parametrize("package", PACKAGES)
def test_no_function_is_longer_than_80_lines_outside_the_kernels(package):
    long = []
    for name, tree in MODULES.items():
        if not name.startswith(package) or name.startswith("posture_gym.kernels"):
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{name}.{node.name}: {lines} lines")
    assert not long


def test_every_subpackage_says_what_lives_in_it():
    for name in _packages():
        doc = ast.get_docstring(MODULES[name])
        assert doc, f"{name} has no docstring"
        assert len(doc.splitlines()[0]) <= 110, name


def test_no_face_hides_a_submodule_behind_a_name():
    """``import posture_gym.x.y`` is the module y, never a name ``y`` that x re-exports."""
    hidden = []
    for package in _packages():
        faces = {
            a.asname or a.name
            for n in MODULES[package].body
            if isinstance(n, ast.ImportFrom) and n.module != package  # not its own submodules
            for a in n.names
        }
        hidden += [f"{package}.{name}" for name in faces if f"{package}.{name}" in MODULES]
    assert not hidden


def test_the_deprecated_modules_only_re_export_and_warn():
    for old in DEPRECATED:
        tree = MODULES[f"posture_gym.{old}"]
        defined = [n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
        assert defined in ([], ["_from_run"]), old  # the policy gives ILQRPolicy back from_run
        assert "warn_moved(__name__" in ast.unparse(tree), old


def test_ci_runs_the_readmes_test_command():
    """``.ci/run`` runs README's second set-up command (after its own fresh venv)."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    commands = re.search(r"```bash\n(.*?)```", readme, re.S).group(1).strip().splitlines()
    assert len(commands) == 2 and " && python -m pytest" in commands[1]
    test_part = commands[1].split("&& ", 2)[2]  # after "python3 -m venv .venv && . .venv/bin/activate"
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").strip().splitlines()
    assert ci[-1] == test_part


NON_GOOGLE = re.compile(
    r"^\s*(?:Parameters|Returns|Raises|Yields|Attributes|Examples|Notes)\n\s*-{3,}\s*$"  # NumPy
    r"|^\s*:(?:param|type|returns?|rtype|raises?)\b",  # Sphinx field lists
    re.MULTILINE,
)


def test_every_docstring_is_in_one_style_google():
    """The API reference reads Google-style sections (napoleon); no NumPy or Sphinx fields."""
    other = []
    for name, tree in modules().items():
        for node in ast.walk(tree):
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                doc = ast.get_docstring(node, clean=True)
                if doc and NON_GOOGLE.search(doc):
                    other.append(f"{name}.{getattr(node, 'name', '')}")
    assert not other
    assert NON_GOOGLE.search("Returns\n-------\nx") and NON_GOOGLE.search(":param x: y")
    assert not NON_GOOGLE.search("Returns:\n    x")
