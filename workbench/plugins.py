"""The plugin registry: entry-point groups bound to their protocols, loaded lazily, checked at load.

Groups (declared in ``setup.cfg`` under ``[options.entry_points]``; the protocols are in
:mod:`workbench.protocols`):

``workbench.landmark_detectors``
    factories (keyword options) returning a :class:`~workbench.protocols.LandmarkDetector`.
``workbench.face_models``
    factories ``(directory=None)`` returning a :class:`~workbench.protocols.FaceModelLike`;
    :func:`workbench.model.sfm.load_model` picks one by name (``$WORKBENCH_FACE_MODEL``,
    default ``sfm``).
``workbench.sketch_matchers``
    factories ``(groups, sigma)`` returning a :class:`~workbench.protocols.StrokeMatcher`.
``workbench.warpers_2d``
    factories (keyword options) returning a :class:`~workbench.protocols.Warper2D`, the paper's
    2D baseline.
``workbench.transfer_solvers``
    factories ``(weights)`` returning a :class:`~workbench.protocols.TransferSolver`.

A third party adds a plugin the same way, in its own package's metadata (docs/plugins.md); the
command line's choices and the window's menus are read from here, so it appears in both.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from workbench import protocols
from workbench.core.errors import WorkbenchError

__all__ = ["GROUPS", "KINDS", "PluginKind", "available", "names", "load", "check", "problems"]


@dataclass(frozen=True)
class PluginKind:
    """One kind of plugin: its entry-point group, protocol and what its factory takes."""

    group: str
    protocol: type
    factory_arguments: str
    label: str


KINDS = {k.group: k for k in (
    PluginKind("workbench.landmark_detectors", protocols.LandmarkDetector, "keyword options", "landmark detector"),
    PluginKind("workbench.face_models", protocols.FaceModelLike, "directory=None", "face model"),
    PluginKind("workbench.sketch_matchers", protocols.StrokeMatcher, "(groups, sigma)", "sketch matcher"),
    PluginKind("workbench.warpers_2d", protocols.Warper2D, "keyword options", "2D warper"),
    PluginKind("workbench.transfer_solvers", protocols.TransferSolver, "(weights)", "transfer solver"),
)}
GROUPS = tuple(KINDS)

# The plugins that come with the workbench, listed first (in this order) where a menu offers a choice.
_FIRST = {"workbench.sketch_matchers": ("hmm", "geometry", "learned"),
          "workbench.transfer_solvers": ("dt", "biharmonic", "arap"),
          "workbench.landmark_detectors": ("dlib", "mediapipe")}


def available(group: str) -> dict:
    """Entry points of ``group`` by name (nothing is imported)."""
    return {ep.name: ep for ep in entry_points(group=group)}


def names(group: str) -> list:
    """The installed plugin names of ``group``: the first-party ones in their usual order, then the others
    sorted (what the command line's choices and the window's menus show)."""
    found = set(available(group))
    first = [n for n in _FIRST.get(group, ()) if n in found]
    return first + sorted(found - set(first))


def _accepts(method, spec: inspect.Signature) -> list:
    """What ``method`` (a bound method) lacks to be called as ``spec`` (the protocol's, with self) says."""
    try:
        sig = inspect.signature(method)
    except (TypeError, ValueError):
        return []  # a builtin without a signature: trust it
    params = list(sig.parameters.values())
    kinds = {p.kind for p in params}
    wanted = list(spec.parameters.values())[1:]
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    lacks = []
    n_pos = sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in wanted)
    if len(positional) < n_pos and inspect.Parameter.VAR_POSITIONAL not in kinds:
        lacks.append(f"{n_pos} positional arguments (it takes {len(positional)})")
    takes = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    for p in wanted:
        if p.kind == p.KEYWORD_ONLY and p.name not in takes and inspect.Parameter.VAR_KEYWORD not in kinds:
            lacks.append(f"the keyword {p.name}=")
    required = [p.name for p in params[n_pos:] if p.default is p.empty
                and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in {w.name for w in wanted}]
    lacks += [f"no required argument {r!r} (the protocol does not pass it)" for r in required]
    return lacks


def _members(protocol: type) -> list:
    """The attributes and methods a protocol class declares (its own and its bases', not Protocol's)."""
    out = set()
    for cls in protocol.__mro__:
        if cls.__module__ in ("typing", "builtins"):
            continue
        out |= set(getattr(cls, "__annotations__", {}))
        out |= {k for k, v in vars(cls).items() if inspect.isfunction(v) and not k.startswith("_")}
    return sorted(out)


def problems(obj: Any, protocol: type) -> list:
    """What ``obj`` lacks to satisfy ``protocol``: missing attributes and methods, and method signatures
    that cannot take the protocol's arguments. Empty if it satisfies it."""
    out = []
    for attr in _members(protocol):
        if not hasattr(obj, attr):
            out.append(f"no attribute {attr!r}")
            continue
        spec = getattr(protocol, attr, None)
        if inspect.isfunction(spec):
            method = getattr(obj, attr)
            if not callable(method):
                out.append(f"{attr!r} is not callable")
            else:
                out += [f"{attr}() needs {why}" for why in _accepts(method, inspect.signature(spec))]
    if hasattr(obj, "name") and not isinstance(getattr(obj, "name"), str):
        out.append("'name' is not a str")
    return out


def check(obj: Any, protocol: type, label: str) -> Any:
    """``obj`` if it satisfies ``protocol``; else a :class:`WorkbenchError` naming ``label`` and what is missing."""
    missing = problems(obj, protocol)
    if missing:
        raise WorkbenchError(f"{label} does not implement {protocol.__name__}: " + "; ".join(missing))
    return obj


def load(group: str, name: str, protocol: type | None = None, **kwargs: Any) -> Any:
    """Import plugin ``name`` of ``group``, call its factory with ``kwargs``, and check the object against the
    group's protocol (or ``protocol``, a narrower one).

    Raises
    ------
    WorkbenchError
        No such plugin (the message lists the installed ones), its import or factory fails, or what the
        factory returns does not satisfy the protocol (the message names the plugin and what it lacks).
    """
    eps = available(group)
    if name not in eps:
        known = ", ".join(names(group)) or "none installed"
        raise WorkbenchError(f"no plugin {name!r} in {group} (available: {known})")
    label = f"plugin {name!r} of {group} ({eps[name].value})"
    try:
        factory = eps[name].load()
    except (ImportError, AttributeError) as exc:
        raise WorkbenchError(f"{label} cannot be imported: {exc}") from None
    obj = factory(**kwargs)
    kind = KINDS.get(group)
    if kind is not None:
        check(obj, kind.protocol, label)
    if protocol is not None and (kind is None or protocol is not kind.protocol):
        if not isinstance(obj, protocol):
            raise WorkbenchError(f"{label} does not implement {protocol.__name__}")
        check(obj, protocol, label)
    return obj
