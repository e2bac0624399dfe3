"""The ``Examples`` sections of the stage packages' public docstrings run, and print what they say they print.

Each stage package (the names in its ``__all__``, wherever they are defined) has at least one such
example: a small real computation on real outputs (the face model loaded, a fraction of a frame
rate, a polyline resampled, a square deformed). The doctests are collected through the package-level
names, so they follow a function when its module is split or renamed.
"""

from __future__ import annotations

import doctest
import importlib
import inspect

import numpy as np
import pytest

from test_public_api import STAGES

OPTIONS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def public_doctests(package: str) -> list[doctest.DocTest]:
    """The doctests of a package's public functions and classes (their methods included), each object once."""
    pkg = importlib.import_module(package)
    finder = doctest.DocTestFinder(exclude_empty=True)
    tests, seen = [], set()
    for name in pkg.__all__:
        obj = getattr(pkg, name)
        if not (inspect.isclass(obj) or inspect.isroutine(obj)) or id(obj) in seen:
            continue
        seen.add(id(obj))
        module = inspect.getmodule(obj)
        for test in finder.find(obj, f"{package}.{name}", module=module, globs={}):
            if test.examples:
                tests.append(test)
    return tests


@pytest.mark.parametrize("stage", STAGES)
def test_stage_has_a_doctest_in_an_examples_section(stage):
    tests = public_doctests(f"workbench.{stage}")
    assert tests, f"no public docstring of workbench.{stage} has an Examples section with a doctest"
    for test in tests:
        assert "Examples\n" in inspect.cleandoc(test.docstring or "") and "--------" in test.docstring, \
            f"{test.name}: its doctest is not in a numpydoc Examples section"
    checked = [ex for test in tests for ex in test.examples if ex.want.strip() and not ex.options.get(doctest.SKIP)]
    assert checked, f"workbench.{stage}'s doctests check no output (all skipped, or none prints a value)"


@pytest.mark.parametrize("stage", STAGES)
def test_stage_doctests_pass(stage):
    runner = doctest.DocTestRunner(optionflags=OPTIONS)
    failures = []
    for test in public_doctests(f"workbench.{stage}"):
        out = []
        # numpy's own printing: importing colour-science (another test's) sets legacy="1.13" for the process.
        with np.printoptions(legacy=False):
            result = runner.run(test, out=out.append, clear_globs=True)
        if result.failed:
            failures.append(f"{test.name}:\n{''.join(out)}")
    assert not failures, "\n".join(failures)
