"""Every stage package declares its public names in ``__all__``, and each of them is importable and documented.

Scripts and plugins use the package-level names (``workbench.fitting.fit_file``), which stay put when
a stage's modules are split or renamed; the API reference (docs/api/) is generated from these lists.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

#: The stage packages, in pipeline order; each has its own page in docs/api/.
STAGES = ("model", "video", "fitting", "sketch", "transfer", "contours", "render", "stream", "evaluate")
ROOT = Path(__file__).resolve().parents[1]


def _has_attribute_doc(module, name: str) -> bool:
    """Whether ``name`` is assigned at the top of ``module`` with a ``#:`` comment before it or a string after it
    (the two forms Sphinx's autodoc reads as a data item's documentation)."""
    try:
        source = inspect.getsource(module)
    except (OSError, TypeError):
        return False
    lines = source.splitlines()
    body = ast.parse(source).body
    for i, node in enumerate(body):
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) \
            else []
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            if node.lineno >= 2 and lines[node.lineno - 2].lstrip().startswith("#:"):
                return True
            after = body[i + 1] if i + 1 < len(body) else None
            return isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant) \
                and isinstance(after.value.value, str)
    return False


def documented(package: str, name: str, obj) -> bool:
    """A function, class or module documents itself (``__doc__``); a constant is documented where it is defined."""
    if inspect.isclass(obj) or inspect.isroutine(obj) or inspect.ismodule(obj):
        return bool(inspect.getdoc(obj) and inspect.getdoc(obj).strip())
    # Data: find the module of the package that defines it (the modules the package itself imported).
    modules = [m for n, m in list(sys.modules.items()) if n == package or n.startswith(package + ".")]
    return any(getattr(m, name, None) is obj and _has_attribute_doc(m, name) for m in modules)


@pytest.mark.parametrize("stage", STAGES)
def test_stage_declares_its_public_names(stage):
    pkg = importlib.import_module(f"workbench.{stage}")
    names = getattr(pkg, "__all__", None)
    assert names, f"workbench.{stage} has no __all__"
    assert all(isinstance(n, str) for n in names)
    dupes = sorted({n for n in names if names.count(n) > 1})
    assert not dupes, f"workbench.{stage}.__all__ lists {dupes} more than once"
    assert pkg.__doc__ and pkg.__doc__.strip(), f"workbench.{stage} has no docstring"


@pytest.mark.parametrize("stage", STAGES)
def test_every_public_name_is_importable_and_documented(stage):
    package = f"workbench.{stage}"
    pkg = importlib.import_module(package)
    missing = [n for n in pkg.__all__ if not hasattr(pkg, n)]
    assert not missing, f"{package}.__all__ names {missing}, which {package} does not define"
    scope: dict = {}
    exec(f"from {package} import *", scope)  # noqa: S102  (what a script's star import gets)
    assert set(pkg.__all__) <= set(scope)
    undocumented = [n for n in pkg.__all__ if not documented(package, n, getattr(pkg, n))]
    assert not undocumented, f"{package}: no docstring (or #: comment, for data) on {undocumented}"


def test_importing_workbench_stays_light():
    """``import workbench`` loads no stage (its top-level calls load on first use), and no stage pulls in Qt or eos."""
    code = ("import sys, workbench; assert not [m for m in sys.modules if m.startswith('workbench.')], "
            "sorted(m for m in sys.modules if m.startswith('workbench.'))\n"
            f"import importlib\nfor s in {STAGES!r}: importlib.import_module('workbench.' + s)\n"
            "heavy = [m for m in ('PySide6', 'pyvistaqt', 'qtpy', 'eos', 'matplotlib') if m in sys.modules]\n"
            "assert not heavy, heavy\n")
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
