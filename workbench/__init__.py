"""workbench: sketch-based face editing in videos (Zhao et al., Computers & Graphics 2019)."""

import os

# numba's OpenMP threads (the parallel MLS kernels) otherwise spin for a while after every parallel
# loop, and on a 2-core machine that spinning takes the CPU from the rendering that follows: at 720p
# it made the face render 16.7 ms instead of 8.9 ms and the background warp 13.8 ms instead of
# 8.5 ms (docs/benchmarks.md). Read once, when the OpenMP runtime starts; a user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"

#: The calls a script needs (:mod:`workbench.api`), importable from here: ``workbench.fit_video(...)``.
__all__ = ["load_model", "fit_video", "map_strokes", "edit_identity", "render_video", "view", "contour_lines",
           "refine", "__version__"]


def __getattr__(name):
    # Loaded on first use, so that ``import workbench`` (and the command line's start) stays light.
    if name in __all__ and name != "__version__":
        from workbench import api

        return getattr(api, name)
    raise AttributeError(f"module 'workbench' has no attribute {name!r}")
