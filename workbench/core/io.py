"""Atomic file output: write to a temporary name beside the target, then rename."""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path
from typing import Iterator


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left as it
    was (an older file under that name survives untouched).

    Parameters
    ----------
    path : path-like
        Final destination.
    suffix : str, optional
        Suffix of the temporary file (some writers pick the format from it,
        e.g. ``cv2.VideoWriter`` or ``np.savez``). Defaults to the suffix of
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix if suffix is None else suffix
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".part" + suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        # mkstemp creates the file 0600; give it the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _same_file(a: Path, b: Path) -> bool:
    """``a`` and ``b`` name one file: the same path, a symlink to it, or a hard link."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (where a file under ``path`` would be created)."""
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_outputs(outputs, inputs=()) -> None:
    """Before any work: refuse outputs that are inputs, and check that every output can be written.

    Parameters
    ----------
    outputs : iterable of path-like
        What a command will write. A path without a suffix is a folder (a PNG sequence, a bench's
        output directory); any other is a file.
    inputs : iterable of path-like
        What it reads (paths that do not exist, such as ``camera:0``, are ignored).

    Raises
    ------
    InputFileError
        An output resolves to an input (same path, symlink or hard link) or to another output; or
        the folder it goes in cannot be written (a file stands where a folder should be, or creating
        a file there fails); or a file output is an existing folder. Nothing has been written.
    """
    from workbench.core.errors import InputFileError

    outs = [Path(o) for o in outputs if o is not None]
    ins = [Path(i) for i in inputs if i is not None and Path(i).exists()]
    for k, o in enumerate(outs):
        for i in ins:
            if _same_file(o, i):
                raise InputFileError(o, f"is the same file as the input {i}: writing it would destroy the input; "
                                        f"choose another output (nothing was written)")
        for other in outs[:k]:
            if _same_file(o, other):
                raise InputFileError(o, f"is given twice as an output (also as {other}); nothing was written")
        folder_output = o.suffix == ""
        if not folder_output and o.is_dir():
            raise InputFileError(o, "is a folder, but a file is to be written there")
        existing = _nearest_existing(o if folder_output else o.parent)
        if not existing.is_dir():
            raise InputFileError(o, f"cannot be written: {existing} is a file, not a folder")
        try:
            fd, probe = tempfile.mkstemp(prefix=".workbench-probe-", dir=existing)
        except OSError as exc:
            raise InputFileError(o, f"cannot be written: creating a file in {existing} fails "
                                    f"({exc.strerror or exc}); nothing was done") from None
        os.close(fd)
        os.unlink(probe)


def check_free_space(path: str | os.PathLike, needed: int, what: str) -> None:
    """Refuse to start writing ``path`` when its file system has less than ``needed`` bytes free.

    Parameters
    ----------
    path : path-like
        The output (it need not exist; its nearest existing folder is asked).
    needed : int
        The output's estimated size in bytes.
    what : str
        What is to be written, for the message ("216 frames of 480x480").

    Raises
    ------
    InputFileError
        Too little space; nothing has been written.
    """
    import shutil

    from workbench.core.errors import InputFileError

    folder = _nearest_existing(Path(path).absolute().parent)
    free = shutil.disk_usage(folder).free
    if free < needed:
        raise InputFileError(path, f"cannot be written: {what} need about {needed / 1e6:.1f} MB, and {folder} "
                                   f"has {free / 1e6:.1f} MB free; nothing was done")


def file_checksum(path: str | os.PathLike) -> str:
    """First 16 hex digits of a file's SHA-256 (links derived files to the file they were made from)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


def check_performance(meta: dict, performance_checksum: str, path) -> None:
    """Refuse an edit (its ``meta``) made for another Performance than the one with ``performance_checksum``.

    Sketch edits and identity edits record the checksum of the Performance they were made from.

    Raises
    ------
    FormatVersionError
    """
    from workbench.core.errors import FormatVersionError

    if meta.get("performance_checksum") != performance_checksum:
        raise FormatVersionError(path, f"was made for another Performance file (checksum "
                                       f"{meta.get('performance_checksum')}, this one is {performance_checksum})")


def read_versioned_npz(path: str | os.PathLike, fmt: str, version: int | tuple, what: str, arrays: tuple,
                       hint: str = "", *, skip: tuple = ()) -> tuple[dict, dict]:
    """Read a workbench ``.npz`` with a JSON ``meta`` entry, checking its format, version and arrays.

    Parameters
    ----------
    path : path-like
    fmt : str
        Expected ``meta["format"]``.
    version : int or tuple of int
        Expected ``meta["version"]`` (any of them; the last is the newest).
    what : str
        The kind of file, for messages ("Performance", "identity-edit").
    arrays : tuple of str
        Arrays that must be present.
    hint : str
        Appended to the version message (what to do instead).
    skip : tuple of str
        Arrays checked for presence but not read (a caller reads them by rows, :func:`npz_rows`).

    Returns
    -------
    data : dict
        Arrays by name (``meta`` and ``skip`` removed).
    meta : dict

    Raises
    ------
    InputFileError
        Missing, not an ``.npz``, no or corrupt ``meta``, another format, arrays missing.
    FormatVersionError
        Another version.
    """
    import json
    import zipfile

    import numpy as np

    from workbench.core.errors import FormatVersionError, InputFileError

    path = Path(path)
    if not path.exists():
        raise InputFileError(path, "file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files if k not in skip}
            present = set(z.files)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise InputFileError(path, f"not a workbench {what} file (.npz): {exc}") from None
    if "meta" not in data:
        raise InputFileError(path, f"not a workbench {what} file: no 'meta' entry")
    try:
        meta = json.loads(str(data.pop("meta")))
    except json.JSONDecodeError as exc:
        raise InputFileError(path, f"corrupt 'meta' JSON ({exc})") from None
    if meta.get("format") != fmt:
        raise InputFileError(path, f"not a {what} file (format is {meta.get('format')!r})")
    versions = version if isinstance(version, tuple) else (version,)
    if meta.get("version") not in versions:
        readable = " and ".join(str(v) for v in versions)
        raise FormatVersionError(path, f"{what} format version {meta.get('version')} is not supported "
                                       f"(this workbench reads version {readable}){hint}")
    missing = [k for k in arrays if k not in present]
    if missing:
        raise InputFileError(path, f"{what} file lacks arrays: {', '.join(missing)}")
    return data, meta


def _npy_header(fh) -> tuple:
    """Shape, dtype and the byte count of one row (first axis) of the ``.npy`` stream ``fh``, left at its data.

    The header is numpy's own format (:mod:`numpy.lib.format`), read by numpy's reader.
    """
    import numpy as np

    version = np.lib.format.read_magic(fh)
    readers = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
    if version not in readers:
        raise ValueError(f".npy format version {version} cannot be read by rows")
    shape, fortran, dtype = readers[version](fh)
    if fortran and len(shape) > 1:
        raise ValueError("a Fortran-ordered array cannot be read by rows")
    if dtype.hasobject:
        raise ValueError("an object array cannot be read by rows")
    row = dtype.itemsize * int(np.prod(shape[1:], dtype=np.int64)) if shape else dtype.itemsize
    return tuple(shape), dtype, row


def npz_headers(path: str | os.PathLike) -> dict:
    """``{name: (shape, dtype)}`` of the arrays of an ``.npz``, from their headers only (no data is read)."""
    import zipfile

    out = {}
    with zipfile.ZipFile(path) as zf:
        for name in zf.namelist():
            if name.endswith(".npy"):
                with zf.open(name) as fh:
                    out[name[:-4]] = _npy_header(fh)[:2]
    return out


def npz_rows(path: str | os.PathLike, names, a: int, b: int) -> dict:
    """Rows ``a <= t < b`` (first axis) of the arrays ``names`` of an ``.npz``, in memory of those rows only.

    A compressed member is decompressed as a stream up to row ``b``, the rows before ``a`` read past in
    blocks of 1 MiB, so a worker can take its chunk of an hour's fit without holding the hour.

    Returns
    -------
    dict
        ``{name: array}``, each of ``max(0, min(b, T) - a)`` rows.
    """
    import zipfile

    import numpy as np

    out = {}
    with zipfile.ZipFile(path) as zf:
        for name in names:
            with zf.open(name + ".npy") as fh:
                shape, dtype, row = _npy_header(fh)
                lo, hi = max(0, int(a)), max(max(0, int(a)), min(int(b), shape[0]))
                skip = lo * row
                while skip > 0:  # read past in small blocks (zipfile's own seek reads 16 MB at a time)
                    got = len(fh.read(min(skip, 1 << 20)))
                    if not got:
                        break
                    skip -= got
                buf = fh.read((hi - lo) * row)
                if len(buf) != (hi - lo) * row:
                    raise ValueError(f"{name} ends before row {hi}")
                out[name] = np.frombuffer(buf, dtype).reshape((hi - lo,) + shape[1:]).copy()
    return out


def write_npz_joined(path: str | os.PathLike, sources: list, names, whole: dict) -> None:
    """An ``.npz`` (deflated) of the arrays ``names`` joined along their first axis from the ``.npz`` files
    ``sources`` in order, plus the arrays ``whole``, in memory of a few megabytes whatever the length.

    Each joined array's rows are copied from its sources as bytes, behind one header written by numpy's
    format writer: the file is what :func:`numpy.savez_compressed` would write of the concatenation.

    Raises
    ------
    ValueError
        A source's array has another dtype or row shape than the first source's.
    """
    import zipfile

    import numpy as np

    heads = [npz_headers(s) for s in sources]
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in names:
            shape0, dtype = heads[0][name]
            for src, h in zip(sources, heads):
                if h[name][1] != dtype or h[name][0][1:] != shape0[1:]:
                    raise ValueError(f"{src}: {name} is {h[name][1]} {h[name][0]}, the first part's "
                                     f"{dtype} {shape0}")
            rows = sum(h[name][0][0] for h in heads)
            header = {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                      "shape": (rows,) + tuple(shape0[1:])}
            with zf.open(name + ".npy", "w", force_zip64=True) as out:
                np.lib.format.write_array_header_2_0(out, header)
                for src in sources:
                    with zipfile.ZipFile(src) as part, part.open(name + ".npy") as fh:
                        _npy_header(fh)
                        while block := fh.read(1 << 20):
                            out.write(block)
        for name, value in whole.items():
            with zf.open(name + ".npy", "w", force_zip64=True) as out:
                np.lib.format.write_array(out, np.asanyarray(value), allow_pickle=False)


def read_json(path: str | os.PathLike, problem: str = "not valid JSON"):
    """The decoded JSON document of ``path``; errors name the file (``problem`` when it is not JSON).

    Python's decoder accepts NaN and Infinity, so a stroke with such values reaches the per-stroke
    checks of its reader instead of failing the whole file.

    Raises
    ------
    InputFileError
        Missing, unreadable, or not JSON (``problem``, with the decoder's message).
    """
    import json

    from workbench.core.errors import InputFileError

    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputFileError(path, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f"cannot be read as text ({exc})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputFileError(path, f"{problem} ({exc})") from None


def read_format_json(path: str | os.PathLike, fmt: str, version: int, what: str) -> dict:
    """A JSON document with ``"format": fmt`` and ``"version": version`` (a workbench file of kind ``what``).

    Raises
    ------
    InputFileError
        Not JSON, or not such a file.
    FormatVersionError
        Another version.
    """
    from workbench.core.errors import FormatVersionError, InputFileError

    path = Path(path)
    doc = read_json(path, f"not a JSON {what}")
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise InputFileError(path, f"not a workbench {what}")
    if doc.get("version") != version:
        raise FormatVersionError(path, f"{what} version {doc.get('version')!r} is not supported "
                                       f"(this workbench reads version {version})")
    return doc


def frame_range(text: str) -> tuple:
    """``--frames`` of the command line: ``A:B`` (frames A to B-1), ``A:`` (A to the end), ``:B``, or
    ``N`` (the first N frames). Non-negative numbers only; an empty range is refused.

    Returns
    -------
    (start, stop) : (int, int)
        ``stop`` is 10**9 for "to the end"; the command clips it to the video's length and refuses a
        start past the end (:func:`check_frame_range`).

    Raises
    ------
    argparse.ArgumentTypeError
    """
    import argparse

    a, sep, b = text.partition(":")
    try:
        start, stop = (0, int(a)) if not sep else (int(a) if a else 0, int(b) if b else 10**9)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give A:B, A:, :B or N with whole numbers") from None
    if start < 0 or stop < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: frame numbers count from 0 (negative ones are not accepted)")
    if stop <= start:
        raise argparse.ArgumentTypeError(f"{text!r} is an empty range: the stop frame must be after the start "
                                         f"(A:B covers frames A to B-1)")
    return start, stop


def check_frame_range(path, frames, frame_count: int) -> tuple:
    """``frames`` (start, stop) clipped to a video of ``frame_count`` frames; refused if it starts past the end.

    Raises
    ------
    InputFileError
    """
    if frames is None:
        return 0, frame_count
    start, stop = int(frames[0]), min(int(frames[1]), frame_count)
    if start >= frame_count:
        from workbench.core.errors import InputFileError

        raise InputFileError(path, f"has {frame_count} frames (0-{frame_count - 1}): --frames starts at {start}, "
                                   f"past the end")
    return start, stop

