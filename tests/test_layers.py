"""Imports follow the data flow (docs/design.md, "Layers"): every module's imports, parsed with ``ast``."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Lowest first. A module may import its own unit and units below it, never one above.
LAYERS = (
    # core: no workbench stage
    "core", "protocols", "plugins",
    # the stages, in the order of the data flow
    "model", "video", "fitting", "sketch", "transfer", "render", "contours", "stream",
    # scale-out: many of the stages' jobs on Dask; the stages' results as other tools' files
    "batch", "export",
    # tools
    "viz", "evaluate",
    # interfaces
    "api", "gui", "cli",
)
#: Imports against the direction, each with why it is allowed.
EXCEPTIONS = {
    ("workbench.evaluate.bench_scrub", "gui"): "the scrubbing benchmark measures the window itself",
}
#: What plugins (workbench_plugins) may not import: they build on the library, not on its tools or interfaces.
NOT_FOR_PLUGINS = ("gui", "evaluate", "api", "cli")


def unit(module: str) -> str | None:
    """The layer unit of a module name: workbench.<unit>..., 'workbench_plugins', or None (not ours)."""
    parts = module.split(".")
    if parts[0] == "workbench_plugins":
        return "workbench_plugins"
    if parts[0] != "workbench":
        return None
    if len(parts) == 1:
        return "workbench"
    return "cli" if parts[1] == "cli_reference" else parts[1]


def module_name(path: Path, root: Path = ROOT) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts[1:] if rel.parts[0] == "plugins" else rel.parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path):
    """(line, imported module) of every absolute import in the file, at any depth (lazy ones too)."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from ((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.lineno, node.module


def violations(root: Path = ROOT) -> list:
    out = []
    files = sorted((root / "workbench").rglob("*.py")) + sorted((root / "plugins").rglob("*.py"))
    for path in files:
        mod = module_name(path, root)
        src = unit(mod)
        for line, target in imports(path):
            dst = unit(target)
            if dst is None or dst == src or dst == "workbench":
                continue  # third-party, its own unit, or the package's version and lazy top-level API
            where = f"{path.relative_to(root)}:{line} imports {target}"
            if src == "workbench_plugins":
                if dst in NOT_FOR_PLUGINS:
                    out.append(where + " (a plugin may not import the tools or interfaces)")
            elif dst == "workbench_plugins":
                if src not in ("evaluate", "gui", "cli"):
                    out.append(where + " (the library may not import a plugin; it loads plugins by name)")
            elif src not in LAYERS or dst not in LAYERS:
                out.append(where + f" (unit {src if src not in LAYERS else dst} has no layer: add it to LAYERS)")
            elif LAYERS.index(dst) > LAYERS.index(src) and (mod, dst) not in EXCEPTIONS:
                out.append(where + f" ({src} is below {dst})")
    return out


def test_imports_follow_the_data_flow():
    found = violations()
    assert not found, "imports against the layers of docs/design.md:\n" + "\n".join(found)


def test_every_package_has_a_layer_and_the_rule_can_fail():
    packages = {p.name for p in (ROOT / "workbench").iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    modules = {p.stem for p in (ROOT / "workbench").glob("*.py") if p.stem not in ("__init__", "cli_reference")}
    assert packages | modules <= set(LAYERS), (packages | modules) - set(LAYERS)
    design = (ROOT / "docs" / "design.md").read_text()
    assert " -> ".join(("model", "video", "fitting", "sketch", "transfer", "render", "contours", "stream")) in design


def test_the_rule_reports_imports_against_the_flow(tmp_path):
    files = {"workbench/fitting/fit.py": "def f():\n    from workbench.evaluate.synth import x\n",
             "workbench/render/video_render.py": "from workbench_plugins.warp2d import propagate_edit\n",
             "workbench/transfer/identity_edit.py": "import numpy\nfrom workbench.sketch.sketch_edit import SketchEdit\n",
             "plugins/workbench_plugins/matchers.py": "from workbench.evaluate.synth import _head_rotation\n"}
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    found = violations(tmp_path)
    assert sorted(f.split(" (")[0] for f in found) == [
        "plugins/workbench_plugins/matchers.py:1 imports workbench.evaluate.synth",
        "workbench/fitting/fit.py:2 imports workbench.evaluate.synth",
        "workbench/render/video_render.py:1 imports workbench_plugins.warp2d"], found
