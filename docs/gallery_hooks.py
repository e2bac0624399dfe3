"""The example gallery's hooks (docs/conf.py names them): each example's command line, and its pictures.

The examples (examples/*.py) take ``--out DIR --small`` and write their pictures with OpenCV (or save a
matplotlib figure) into DIR, announcing each with a ``wrote PATH`` line. In the gallery every example gets
its own folder under :data:`GALLERY_OUT` (a temporary folder, or ``$WORKBENCH_GALLERY_OUT``; never
docs/images/), and :func:`picture_scraper` shows on the example's page the pictures that appeared there.
"""

from __future__ import annotations

import ast
import os
import shutil
import sys
import tempfile
from pathlib import Path

#: Where the examples write their pictures while the gallery is built (never docs/images/).
GALLERY_OUT = Path(os.environ.get("WORKBENCH_GALLERY_OUT") or tempfile.mkdtemp(prefix="workbench-gallery-"))
GALLERY_OUT.mkdir(parents=True, exist_ok=True)
#: The picture suffixes the scraper picks up from an example's output folder.
PICTURES = (".png", ".jpg", ".jpeg")


def example_out(src_file) -> Path:
    """The folder an example writes into during the build (its ``--out``): one per example."""
    return GALLERY_OUT / Path(src_file).stem


def shared_fit() -> Path:
    """A fit of d18 frames 0-59, made once per build and passed to the examples that take ``--performance``
    (as tests/test_examples.py does), so that the gallery fits d18 once instead of once per example."""
    path = GALLERY_OUT / "d18_0_60.perf.npz"
    if not path.exists():
        from workbench.core.paths import demo_video
        from workbench.fitting import fit_file

        result, _ = fit_file(demo_video(), frames=(0, 60))  # what `workbench fit --frames 0:60` does
        result.performance.save(path)
    return path


def reset_argv(gallery_conf, script_vars) -> list[str]:
    """The command line of an example in the gallery: ``--out <its folder> --small``, plus the shared fit for the
    examples whose usage line offers ``[--performance FILE]``."""
    src = Path(script_vars["src_file"])
    out = example_out(src)
    shutil.rmtree(out, ignore_errors=True)
    argv = ["--out", str(out), "--small"]
    if "[--performance" in (ast.get_docstring(ast.parse(src.read_text())) or ""):  # its usage line offers it
        argv += ["--performance", str(shared_fit())]
    return argv


def picture_scraper(block, block_vars, gallery_conf) -> str:
    """sphinx-gallery image scraper: the pictures an example wrote into its ``--out`` folder.

    The examples draw with OpenCV and save files, so there is no figure to grab: after each code block
    this copies the pictures that appeared (or changed) in the example's folder since the last block, in
    the order they were written, to the paths sphinx-gallery hands out, and returns their reST.
    """
    from sphinx_gallery.scrapers import figure_rst

    out = example_out(block_vars["src_file"])
    seen = block_vars.setdefault("workbench_pictures_seen", {})
    new = []
    if out.is_dir():
        for f in sorted(out.iterdir(), key=lambda p: (p.stat().st_mtime_ns, p.name)):
            if f.is_file() and f.suffix.lower() in PICTURES and seen.get(f) != f.stat().st_mtime_ns:
                seen[f] = f.stat().st_mtime_ns
                new.append(f)
    # Figures an example made with matplotlib are in its files already (it saved them); close them here.
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")
    paths = []
    for f, target in zip(new, block_vars["image_path_iterator"]):
        ext = ".jpg" if f.suffix.lower() in (".jpg", ".jpeg") else ".png"
        dest = Path(target).with_suffix(ext)
        shutil.copyfile(f, dest)
        paths.append(str(dest))
    return figure_rst(paths, gallery_conf["src_dir"])


