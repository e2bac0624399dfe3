"""A small cache of values computed from mesh arrays (normals, topology, curvature, texture rasters).

Those values depend on the mesh (or its texture layout) only, not on the view
or the frame: orbiting one mesh in the window, rendering every frame of a
video with one topology, or extracting a refinement's before and after reuse
them. Keys are hashes of the arrays' contents, so an edited mesh never gets
the values of the original one.
"""

from __future__ import annotations

import hashlib

import numpy as np

_CACHE: dict = {}
#: Entries kept; the oldest goes first.
MAX_ENTRIES = 32


def digest(a: np.ndarray) -> str:
    """Hash (hex) of an array's contents, dtype and shape."""
    a = np.ascontiguousarray(a)
    h = hashlib.sha1(a.tobytes())
    h.update(f"{a.dtype.str}{a.shape}".encode())
    return h.hexdigest()


def per_mesh(name: str, digests: tuple, compute):
    """``compute()`` for the arrays with these :func:`digest` values, computed once while cached.

    Arrays in the value (or directly in a tuple value) are made read-only, since every caller shares them.
    """
    key = (name,) + tuple(digests)
    if key not in _CACHE:
        value = compute()
        for a in value if isinstance(value, tuple) else (value,):
            if isinstance(a, np.ndarray):
                a.setflags(write=False)
        if len(_CACHE) >= MAX_ENTRIES:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = value
    return _CACHE[key]
