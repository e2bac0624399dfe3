"""Sphinx configuration of the workbench documentation site.

Build it from the repository root (``pip install -e ".[docs]"`` first)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

The user guide is the Markdown pages of docs/ (MyST); the API reference is
generated from each stage package's ``__all__`` (docs/api/, stubs in
docs/api/generated/); the example gallery runs every script of examples/
with ``--small`` (docs/auto_examples/, their pictures through the scraper
below). None of the generated folders is committed (.gitignore).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
# The package and the first-party plugins from this checkout, whether or not it is pip-installed.
sys.path[:0] = [str(ROOT), str(ROOT / "plugins")]

import workbench  # noqa: E402

project = "workbench"
author = "the workbench authors"
copyright = "the workbench authors; the method: Zhao et al., Computers & Graphics 2019"  # noqa: A001
version = release = workbench.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "myst_nb",  # MyST Markdown (it includes myst_parser) and the notebooks of docs/notebooks
    "sphinx_gallery.gen_gallery",
]
# sphinx.ext.intersphinx is deliberately not enabled: the build must not need the network.

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"
templates_path = ["_templates"]
# docs/README.md is the index for reading the pages on a forge (it links ../README.md and ../examples/,
# which are outside this site); here index.rst is, so README.md is left out.
# auto_examples/*.ipynb: sphinx-gallery's download copies of the examples, not pages (myst-nb would run them).
exclude_patterns = ["_build", "README.md", "auto_examples/*.ipynb", "**/.ipynb_checkpoints"]

# -- MyST-NB: the notebooks are stored without outputs and run here, as tests/test_notebooks.py runs them -----
# (their 3D cells render off screen: .ci/run builds the site under xvfb-run). An error in a cell fails the build.
nb_execution_mode = "force"
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_merge_streams = True

# -- MyST: the existing Markdown pages ----------------------------------------------------------------
myst_heading_anchors = 4  # GitHub-style #anchors for headings down to ####, as the pages link them
myst_enable_extensions = ["dollarmath"]
suppress_warnings = []

# -- API reference: autodoc + autosummary + numpydoc ----------------------------------------------------
autosummary_generate = True
autosummary_ignore_module_all = False  # a stage page lists its package's __all__, re-exported names included
autosummary_imported_members = False
autodoc_default_options = {"members": True}
autodoc_typehints = "none"  # the numpydoc Parameters sections say the types, with shapes and units
autodoc_member_order = "bysource"
numpydoc_show_class_members = False  # the class template lists members through autodoc
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# -- HTML: the PyData theme -----------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"workbench {release}"
html_theme_options = {
    "header_links_before_dropdown": 4,
    "navigation_depth": 2,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version", "theme-version"],
}
html_show_sourcelink = False

# -- The example gallery --------------------------------------------------------------------------------
# Its command lines and its image scraper are in docs/gallery_hooks.py, named by string: Sphinx caches the
# configuration between builds, and a function in it would make that cache (and -W) fail.
sys.path.insert(0, str(DOCS))
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    # Run every example (the default runs only plot_*.py); _common.py is their shared command line, no example.
    "filename_pattern": r"/[^_][^/]*\.py$",
    "ignore_pattern": r"(^|/)_[^/]*\.py$",
    "reset_argv": "gallery_hooks.reset_argv",
    "image_scrapers": ("gallery_hooks.picture_scraper",),
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "show_memory": False,
    "min_reported_time": 1,
    "backreferences_dir": None,
    "capture_repr": (),
}


# -- Docstring hooks ---------------------------------------------------------------------------------------
def _data_docstring(app, what, name, obj, options, lines):
    """Document a re-exported constant (``workbench.contours.KINDS``) with the ``#:`` comment where it is defined
    (``workbench.contours.extract``): autodoc reads such comments only in the module it is given, and would
    otherwise show the docstring of the value's type."""
    if what not in ("data", "attribute") or "." not in name:
        return
    from sphinx.pycode import ModuleAnalyzer

    package, attr = name.rsplit(".", 1)
    if package not in sys.modules or getattr(sys.modules[package], "__path__", None) is None:
        return  # a module's own constant (or a class attribute): autodoc found its comment already
    value = getattr(sys.modules[package], attr, None)
    for modname, module in sorted(sys.modules.items()):
        if not modname.startswith(package + ".") or getattr(module, attr, None) is not value:
            continue
        try:
            docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
        except Exception:  # noqa: BLE001  (no source to read: try the next module)
            continue
        if ("", attr) in docs:
            lines[:] = list(docs[("", attr)])
            return


def _remove_gallery_out(app, exception):
    """Remove the examples' temporary output folder after the build (unless ``$WORKBENCH_GALLERY_OUT`` named it)."""
    import shutil

    import gallery_hooks

    if not os.environ.get("WORKBENCH_GALLERY_OUT"):
        shutil.rmtree(gallery_hooks.GALLERY_OUT, ignore_errors=True)


def setup(app):
    app.connect("autodoc-process-docstring", _data_docstring, priority=400)
    app.connect("build-finished", _remove_gallery_out)
