"""The package's imports go down its layers, and no modules import each other round: every import (at module
level or inside a function) is read with ``ast``. A module importing ``from activescene.pkg import submodule``
depends on that submodule only; importing a name from a package's ``__init__`` depends on the ``__init__`` (so
a submodule reaching back up to its own package is a circle).

The layers, lowest first (each unit, a sub-package or a top-level module, may import only
units of lower layers, and modules of its own package): what every stage shares (errors, the version, config,
locks, devices, progress, the protocol, the plots), then the stages in the order the data flows."""

from __future__ import annotations

import ast
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "activescene"


def modules() -> dict[str, Path]:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = ("activescene", *path.relative_to(PACKAGE).with_suffix("").parts)
        found[".".join(parts).removesuffix(".__init__")] = path
    return found


def imports(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name in known)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            if module not in known:
                continue
            subs = {f"{module}.{a.name}" for a in node.names if f"{module}.{a.name}" in known}
            out.update(subs)
            if len(subs) < len(node.names):
                out.add(module)
    out.discard(name)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


LAYERS = [
    ("errors", "version"),
    ("config", "locks", "devices", "progress", "protocol", "plots"),
    ("scene",),
    ("render",),
    ("data",),
    ("models",),
    ("query", "viewer"),
    ("active",),
    ("evaluate",),
    ("train",),
    ("fewshot", "demo", "bundle"),
    ("cli", "activescene"),
    ("__main__",),
]
"""Units (``activescene.UNIT...``; ``activescene`` is the package's front) from the bottom up."""


def unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "activescene"


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    rank = {u: i for i, group in enumerate(LAYERS) for u in group}
    bad = []
    for a, targets in sorted(graph.items()):
        for b in sorted(targets):
            ua, ub = unit(a), unit(b)
            if ua != ub and rank[ub] >= rank[ua]:
                bad.append(f"{a} imports {b} ({ua} is not above {ub})")
    return bad


def test_every_import_goes_down_the_layers():
    known = modules()
    graph = {name: imports(name, path, known) for name, path in known.items()}
    units = {unit(m) for m in known}
    placed = {u for group in LAYERS for u in group}
    assert units <= placed, f"units with no layer: {sorted(units - placed)}; add them to LAYERS"
    assert layer_violations(graph) == []


def test_the_layer_check_finds_an_import_upwards():
    assert layer_violations({"activescene.data.x": {"activescene.active.y"}}) == [
        "activescene.data.x imports activescene.active.y (data is not above active)"
    ]
    assert layer_violations({"activescene.active.y": {"activescene.data.x", "activescene.active.z"}}) == []


def test_the_package_imports_have_no_circle():
    known = modules()
    graph = {name: imports(name, path, known) for name, path in known.items()}
    assert graph["activescene.cli"], "the walk found no imports at all: it is broken, not the package clean"
    assert cycles(graph) == [], "import circles (each list imports itself round): " + str(cycles(graph))


def test_the_cycle_finder_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_every_field_of_every_config_has_a_doc():
    """``train --print-config`` prints each field's doc: a field without one is a knob no reader can use."""
    from activescene.config import field_docs
    from activescene.data.config import DatasetConfig
    from activescene.data.sensor import SensorNoise
    from activescene.models.config import ModelConfig
    from activescene.render.appearance import AppearanceConfig
    from activescene.render.base import RenderConfig
    from activescene.scene.config import CameraConfig, ClutterConfig, SceneConfig
    from activescene.train.config import RunConfig, TrainConfig

    classes = [
        RunConfig,
        ModelConfig,
        TrainConfig,
        DatasetConfig,
        SceneConfig,
        CameraConfig,
        ClutterConfig,
        RenderConfig,
        AppearanceConfig,
        SensorNoise,
    ]
    undocumented = [f"{cls.__name__}.{name}" for cls in classes for name, doc in field_docs(cls).items() if not doc]
    assert not undocumented, f"fields without a doc string: {', '.join(undocumented)}"


def test_every_script_is_named_in_the_docs_and_the_index():
    """scripts/ holds what is not a user's verb; each is named in README.md or docs/, so none is an orphan, and
    in scripts/README.md, the index of what each does."""
    root = PACKAGE.parents[1]
    text = "\n".join(p.read_text(encoding="utf-8") for p in [root / "README.md", *sorted((root / "docs").glob("*.md"))])
    scripts = [p.name for p in sorted((root / "scripts").iterdir()) if p.is_file() and p.name != "README.md"]
    orphans = [name for name in scripts if f"scripts/{name}" not in text]
    assert not orphans, f"scripts named in no doc: {orphans}"
    index = (root / "scripts" / "README.md").read_text(encoding="utf-8")
    missing = [name for name in scripts if f"`{name}`" not in index]
    assert not missing, f"scripts missing from scripts/README.md: {missing}"
    listed = set(re.findall(r"^\| `([\w.-]+\.(?:py|sh))` \|", index, re.M))
    assert listed <= set(scripts), f"scripts/README.md lists files that are not there: {sorted(listed - set(scripts))}"


MAX_MODULE_LINES = 450
"""A module past this many lines holds several jobs; split it by job (issue 40's house rule)."""


def test_no_module_is_over_the_size_of_one_job():
    long = {
        name: n
        for name, path in modules().items()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them by job): {long}"


def test_no_formatter_is_switched_off():
    """ruff format lays out every line; a ``fmt: skip`` or ``fmt: off`` hides a line from it (and from review)."""
    root = PACKAGE.parents[1]
    marker = "# fmt: " + "(?:skip|off)"
    found = [
        f"{path.relative_to(root)}:{i}"
        for folder in ("src", "tests", "benchmarks", "scripts", "examples")
        for path in sorted((root / folder).rglob("*.py"))
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if re.search(marker, line)
    ]
    assert not found, f"formatter switched off at: {found[:10]}"
