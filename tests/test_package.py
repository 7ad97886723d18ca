"""The package itself: all importable code lives in ``uavfire`` (no top-level ``train`` or
``eval`` that a user's ``train.py`` could shadow), a wheel ships the MJCF assets, no two
``uavfire`` modules import each other at module level, and imports run one way down the
layers of :data:`LAYERS` (imports inside functions included), no two subpackages needing
each other."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = REPO_ROOT / "uavfire"
ASSETS = ("uavfire/assets/arena.xml", "uavfire/assets/drones/f450.xml", "uavfire/assets/drones/README.md")


def clean_env() -> dict[str, str]:
    """This process's environment without PYTHONPATH, so only the installed package is found."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


# ------------------------------------------------------------------------ one package
@pytest.mark.parametrize("name", ["train", "eval"])
def test_no_top_level_train_or_eval_package(tmp_path: Path, name: str):
    # Run from an empty folder, so that the repository root is not on sys.path.
    result = subprocess.run(
        [sys.executable, "-c", f"import {name}; print({name}.__file__)"],
        cwd=tmp_path,
        env=clean_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode != 0, f"`import {name}` found {result.stdout.strip()}"
    assert f"ModuleNotFoundError: No module named '{name}'" in result.stderr


def test_a_users_train_py_does_not_shadow_the_commands(tmp_path: Path):
    # `uavfire train` once ran a user's train.py from the current folder (a fork bomb).
    for name in ("train", "eval", "render", "bench", "figures"):
        (tmp_path / f"{name}.py").write_text(f"raise SystemExit('{name}.py was imported')\n")
    result = subprocess.run(
        [sys.executable, "-m", "uavfire.cli", "--help"],
        cwd=tmp_path,
        env=clean_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "was imported" not in result.stderr
    assert all(name in result.stdout for name in ("train", "eval", "render", "bench", "figures"))


def test_train_and_eval_folders_hold_no_python():
    for folder in ("train", "eval"):
        assert not list((REPO_ROOT / folder).rglob("*.py")), f"{folder}/ holds Python"


# ------------------------------------------------------------------------ the wheel
def test_wheel_ships_the_assets_and_only_uavfire(tmp_path: Path):
    # Build from a copy, so no build/ or *.egg-info lands in the work tree.
    source = tmp_path / "source"
    shutil.copytree(
        REPO_ROOT,
        source,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "runs", "docs", "build", "dist", "out", "__pycache__", "*.egg-info", ".*_cache"
        ),
    )
    wheels = tmp_path / "wheels"
    command = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index"]
    result = subprocess.run(
        [*command, "--quiet", "-w", str(wheels), str(source)],
        env=clean_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    (wheel,) = wheels.glob("uavfire-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        (top_level,) = [n for n in names if n.endswith(".dist-info/top_level.txt")]
        assert archive.read(top_level).decode().split() == ["uavfire"]
    for asset in ASSETS:
        assert asset in names
    top = {name.split("/")[0] for name in names if not name.split("/")[0].endswith(".dist-info")}
    assert top == {"uavfire"}, f"the wheel holds more than uavfire/: {sorted(top)}"
    modules = {path.relative_to(REPO_ROOT).as_posix() for path in PACKAGE_DIR.rglob("*.py")}
    assert modules <= names, f"modules missing from the wheel: {sorted(modules - names)}"

    # Installed from the wheel (not editable), the package finds its assets and builds a scene.
    target = tmp_path / "installed"
    install = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--quiet"]
    result = subprocess.run(
        [*install, "--target", str(target), str(wheel)], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    code = (
        "import uavfire; from uavfire.env import FireTeamEnv; print(uavfire.__file__); "
        "env = FireTeamEnv(1); env.reset(seed=0); env.close()"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={**clean_env(), "PYTHONPATH": str(target)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert Path(result.stdout.strip()).is_relative_to(target)


# ------------------------------------------------------------------------ import cycles
def module_name(path: Path, root: Path = REPO_ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def module_level_imports(tree: ast.Module) -> list[ast.Import | ast.ImportFrom]:
    """The import statements that run when the module is imported: not those inside
    functions, nor under ``if TYPE_CHECKING:``."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            return
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
            return
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.orelse:
                visit(child)
            return
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def all_imports(tree: ast.Module) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement of the module, at any depth: inside functions and under
    ``if TYPE_CHECKING:`` too."""
    return [node for node in ast.walk(tree) if isinstance(node, ast.Import | ast.ImportFrom)]


def import_graph(package_dir: Path = PACKAGE_DIR, *, everywhere: bool = False) -> dict[str, set[str]]:
    """Module → the ``uavfire`` modules its module-level imports name (``everywhere``: its
    imports at any depth, :func:`all_imports`).  ``from A import x`` points at ``A.x`` when
    that is a module, else at ``A``; importing ``A.B`` also runs the package ``A``'s
    ``__init__``, but that edge is left out (a package that imports its own submodules is no
    cycle)."""
    root = package_dir.parent
    files = {module_name(path, root): path for path in package_dir.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets: set[str] = set()
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in all_imports(tree) if everywhere else module_level_imports(tree):
            if isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
                continue
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            for alias in node.names:
                targets.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in files else base)
        graph[name] = {target for target in targets if target in files and target != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for target in sorted(graph[node]):
            if state.get(target) == 1:
                return [*path[path.index(target) :], target]
            if target not in state and (cycle := visit(target)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_import_graph_sees_the_package():
    graph = import_graph()
    expected = {"uavfire", "uavfire.cli", "uavfire.cli.train", "uavfire.training.trainer", "uavfire.viz"}
    assert expected <= set(graph)
    assert "uavfire.glbackend" in graph["uavfire"]
    assert "uavfire.models.config" in graph["uavfire.cli.train"]
    assert "uavfire.observation" in graph["uavfire.env"]  # from uavfire import observation
    assert "uavfire.rendering" not in graph["uavfire.env"]  # imported inside functions only
    assert "uavfire.rendering" in import_graph(everywhere=True)["uavfire.env"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_no_import_cycle_among_uavfire_modules():
    cycle = find_cycle(import_graph())
    assert cycle is None, "module-level import cycle: " + " -> ".join(cycle)


# ------------------------------------------------------------------------ one-way layers
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    (
        "core",
        (
            "uavfire",
            "uavfire.errors",
            "uavfire.fileio",
            "uavfire.validation",
            "uavfire.outputs",
            "uavfire.scenarios",
            "uavfire.observation",
            "uavfire.dynamics",
            "uavfire.scene",
            "uavfire.fire",
            "uavfire.front",
            "uavfire.reward",
            "uavfire.task",
            "uavfire.env",
            "uavfire.glbackend",
            "uavfire.rendering",
            "uavfire.baselines",
            "uavfire.returns",
            "uavfire.geofence_stress",
        ),
    ),
    ("agents", ("uavfire.agents",)),
    ("models", ("uavfire.models",)),
    ("evaluation", ("uavfire.evaluation",)),
    ("training", ("uavfire.training",)),
    ("experiments", ("uavfire.sweep", "uavfire.benchmark")),
    ("reports", ("uavfire.viz",)),
    ("cli", ("uavfire.cli",)),
)
"""The package's layers, lowest first; each unit (a subpackage, or a module of ``uavfire``
itself) belongs to one.  A module may import from its own layer and the layers below, never
from one above, counting every import at any depth (inside functions too):

- core: the simulation (scenarios, observation, dynamics, scene, fire, front, reward, task,
  env), one frame of it drawn (``rendering``, ``glbackend``) and the fixed policies (``baselines``);
- agents: APE2-TD3, its lean update, team policies, the SB3 vector env;
- models: the ``TrainConfig`` recipe and the model files (below both training and evaluation);
- evaluation: ``uavfire eval``'s loop and summaries;
- training: the trainer, checkpoints, metrics, the choice of a run's best model;
- experiments: sweeps (their tables and figures inside ``uavfire.sweep``) and ``uavfire bench``;
- reports: a run's figures, videos, the scenario overview (``uavfire.viz``);
- cli: the commands, which also hold the steps that follow a training (the model choice,
  figures, video: ``uavfire.cli.train.finish_run``) and hand them to the trainer and the sweep.
"""


def unit_of(module: str) -> str:
    """The subpackage of a module (``uavfire.sweep.runner`` → ``uavfire.sweep``), or the
    module itself for one of ``uavfire``'s own (``uavfire.env``)."""
    return ".".join(module.split(".")[:2])


def layer_of(module: str) -> int:
    """The index in :data:`LAYERS` of the module's layer; ``KeyError`` for a unit in none."""
    unit = unit_of(module)
    for index, (_, units) in enumerate(LAYERS):
        if unit in units:
            return index
    raise KeyError(f"{module}: {unit} is in no layer of LAYERS")


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Every import of ``graph`` from a module into a layer above its own, in words."""
    found = []
    for source, targets in sorted(graph.items()):
        for target in sorted(targets):
            if layer_of(target) > layer_of(source):
                low, high = LAYERS[layer_of(source)][0], LAYERS[layer_of(target)][0]
                found.append(f"{source} ({low}) imports {target} ({high})")
    return found


def mutual_units(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """The pairs of units (subpackages, or modules of ``uavfire``) that import each other."""
    edges = {(unit_of(s), unit_of(t)) for s, targets in graph.items() for t in targets}
    return sorted((a, b) for a, b in edges if a < b and (b, a) in edges)


def test_every_module_has_a_layer():
    for module in import_graph():
        layer_of(module)


def test_imports_run_one_way_down_the_layers():
    found = upward_imports(import_graph(everywhere=True))
    assert not found, "imports into a higher layer:\n" + "\n".join(found)


def test_no_two_subpackages_import_each_other():
    pairs = mutual_units(import_graph(everywhere=True))
    assert not pairs, f"units that import each other: {pairs}"


def write_package(root: Path, modules: dict[str, str]) -> Path:
    """A package ``root/uavfire`` of ``modules`` (dotted name below ``uavfire`` → source)."""
    for name, source in {"": "", **modules}.items():
        parts = name.split(".") if name else []
        folder = root.joinpath("uavfire", *parts[:-1])
        folder.mkdir(parents=True, exist_ok=True)
        for depth in range(len(parts)):  # every folder a package
            init = root.joinpath("uavfire", *parts[:depth], "__init__.py")
            if not init.exists():
                init.write_text("")
        (folder / (f"{parts[-1]}.py" if parts else "__init__.py")).write_text(source)
    return root / "uavfire"


def test_the_layer_check_counts_imports_inside_functions_and_fails_on_a_violation(tmp_path: Path):
    package = write_package(
        tmp_path,
        {
            "env": "def overlay():\n    from uavfire.viz.render import Overlay\n    return Overlay\n",
            "viz.render": "Overlay = object\n",
            "evaluation": "from uavfire.training.model_files import load\n",
            "training.model_files": "load = None\n",
            "training.selection": "def best():\n    from uavfire.evaluation import evaluate\n",
            "sweep.runner": "def run():\n    from uavfire.viz import render\n",
            "viz.sweep_figures": "from uavfire.sweep import runner\n",
        },
    )
    assert "uavfire.viz.render" not in import_graph(package)["uavfire.env"]  # module level only
    graph = import_graph(package, everywhere=True)
    assert graph["uavfire.env"] == {"uavfire.viz.render"}
    assert upward_imports(graph) == [
        "uavfire.env (core) imports uavfire.viz.render (reports)",
        "uavfire.evaluation (evaluation) imports uavfire.training.model_files (training)",
        "uavfire.sweep.runner (experiments) imports uavfire.viz.render (reports)",
    ]
    assert mutual_units(graph) == [
        ("uavfire.evaluation", "uavfire.training"),
        ("uavfire.sweep", "uavfire.viz"),
    ]
    # Two units of one layer may not need each other either.
    same_layer = {"uavfire.sweep.jobs": {"uavfire.benchmark"}, "uavfire.benchmark": {"uavfire.sweep.spec"}}
    assert upward_imports(same_layer) == []
    assert mutual_units(same_layer) == [("uavfire.benchmark", "uavfire.sweep")]
    with pytest.raises(KeyError, match="uavfire.newthing is in no layer"):
        layer_of("uavfire.newthing.module")


# ------------------------------------------------------------------------ pinned versions
def read_pins() -> dict[str, str]:
    """constraints.txt as {canonical name: exact version}; every line must be `name==version`."""
    from packaging.utils import canonicalize_name

    pins = {}
    for line in (REPO_ROOT / "constraints.txt").read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        name, sep, version = line.partition("==")
        assert sep and version and not set(version) & set(" <>=!~,;+"), f"not an exact pin: {line!r}"
        pins[canonicalize_name(name)] = version
    return pins


def test_constraints_pin_every_dependency_exactly():
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11; the pins are made on 3.11
    project = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    declared = [Requirement(r) for r in project["dependencies"] + extras["ray"] + extras["test"]]
    pins = read_pins()
    for requirement in declared:
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{requirement.name} is not pinned in constraints.txt (run `make lock`)"
        assert requirement.specifier.contains(pins[name]), f"{name}=={pins[name]} breaks {requirement}"
    # The Makefile installs torch on its own, before the package: the two pins must agree.
    makefile = (REPO_ROOT / "Makefile").read_text()
    assert f"pip install --quiet torch=={pins['torch']}\n" in makefile
    assert "-c $(CONSTRAINTS)" in makefile


def defined_twice(source: str) -> list[str]:
    """Names a module defines twice with ``def`` or ``class`` at its top level (the later
    silently replaces the earlier for every caller, including the ones above it)."""
    seen: set[str] = set()
    twice = []
    for node in ast.parse(source).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            if node.name in seen:
                twice.append(node.name)
            seen.add(node.name)
    return twice


def test_no_module_defines_a_name_twice():
    assert defined_twice("def f():\n    return g()\n\ndef g(): ...\n\ndef f(): ...\n") == ["f"]
    found = {
        str(path.relative_to(REPO_ROOT)): defined_twice(path.read_text())
        for folder in ("uavfire", "tests")
        for path in sorted((REPO_ROOT / folder).rglob("*.py"))
    }
    assert {path: names for path, names in found.items() if names} == {}


def test_the_suites_slowest_files_exist_and_run_first():
    from types import SimpleNamespace

    from tests.conftest import SLOWEST_FILES, pytest_collection_modifyitems

    assert [name for name in SLOWEST_FILES if not (REPO_ROOT / "tests" / name).is_file()] == []
    names = ["test_agents.py", SLOWEST_FILES[1], "test_zeta.py", SLOWEST_FILES[0], SLOWEST_FILES[1]]
    items = [SimpleNamespace(path=Path("tests") / name, n=n) for n, name in enumerate(names)]
    pytest_collection_modifyitems(items)
    assert [item.n for item in items] == [3, 1, 4, 0, 2]  # listed files first, in list order; stable
    makefile = (REPO_ROOT / "Makefile").read_text()
    assert "--dist loadfile --no-loadscope-reorder" in makefile  # else xdist reorders by count
