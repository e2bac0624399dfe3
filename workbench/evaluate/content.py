"""Content Distance (sec. 9.3 of the paper): how consistent a face's identity stays through a video.

Each frame's face is mapped to an identity embedding and the curve is the L2
distance of every frame's embedding to the first frame's; a lower curve means
a more consistent video. The paper uses OpenFace embeddings; this module uses
dlib's ResNet face-recognition model (``dlib_face_recognition_resnet_model_v1``
from ``face_recognition_models``), 128 numbers per face on the unit sphere,
for which dlib gives 0.6 as the same-person threshold. Distances are therefore
not numerically comparable with the paper's OpenFace curves, only their shape
and the ordering of methods are.

Pipeline of one frame (:meth:`FaceEmbedder.embed`): a face box, either from
dlib's HOG detector or derived from given 68-point landmarks; the 5-point
predictor inside the box; ``dlib.get_face_chip`` (150x150, padding 0.25, the
alignment the recognition model was trained with); the ResNet descriptor.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path
from typing import Iterable, Mapping

import cv2
import numpy as np

from workbench.core.errors import InputFileError, WorkbenchError
from workbench.core.io import atomic_path

#: dlib's threshold on the descriptor distance below which two faces are the same person.
SAME_PERSON_THRESHOLD = 0.6

# A dlib HOG box relative to the bounding box of the 68 landmarks it yields (measured on
# 71 frames of d18 and d13): a square of about the landmarks' larger side, its centre
# 0.10 of that side above the landmarks' centre (spread: 9 % in size, 4 % in offset).
_BOX_SCALE = 1.02
_BOX_SHIFT = (-0.015, -0.10)


class FaceEmbedder:
    """dlib face descriptors of video frames; loads the three models once.

    Parameters
    ----------
    detect_size : int
        Frames are downscaled so that their longer side is at most this many
        pixels before the HOG detector runs (the predictor and the chip use the
        full frame).
    upsample : int
        Times the detector upsamples the (downscaled) frame; when it finds no
        face at ``upsample`` it tries once more at ``upsample + 1``.
    chip_size, padding : int, float
        Face-chip size and padding (dlib's defaults, which the model was trained with).
    """

    def __init__(self, *, detect_size: int = 640, upsample: int = 0, chip_size: int = 150,
                 padding: float = 0.25):
        import dlib
        import face_recognition_models as frm

        self._dlib = dlib
        self._detector = dlib.get_frontal_face_detector()
        self._predictor5 = dlib.shape_predictor(frm.pose_predictor_five_point_model_location())
        self._model = dlib.face_recognition_model_v1(frm.face_recognition_model_location())
        self.detect_size = int(detect_size)
        self.upsample = int(upsample)
        self.chip_size = int(chip_size)
        self.padding = float(padding)

    # -- boxes ------------------------------------------------------------------------------
    def detect(self, gray: np.ndarray) -> np.ndarray | None:
        """The largest HOG face box ``(left, top, right, bottom)`` in full-frame pixels, or None."""
        h, w = gray.shape[:2]
        scale = min(1.0, self.detect_size / max(h, w))
        small = cv2.resize(gray, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA) \
            if scale < 1.0 else gray
        for up in (self.upsample, self.upsample + 1):
            rects = self._detector(small, up)
            if len(rects):
                r = max(rects, key=lambda r: r.area())
                return np.array([r.left(), r.top(), r.right(), r.bottom()], dtype=np.float64) / scale
        return None

    @staticmethod
    def box_from_landmarks(landmarks: np.ndarray) -> np.ndarray | None:
        """A HOG-like square box ``(left, top, right, bottom)`` from (68, 2) landmarks; None if any is NaN."""
        p = np.asarray(landmarks, dtype=np.float64)
        if p.shape != (68, 2):
            raise ValueError(f"landmarks must be (68, 2), got {p.shape}")
        if not np.all(np.isfinite(p)):
            return None
        lo, hi = p.min(0), p.max(0)
        side = max(hi - lo)
        c = (lo + hi) / 2 + np.array(_BOX_SHIFT) * side
        half = _BOX_SCALE * side / 2
        return np.array([c[0] - half, c[1] - half, c[0] + half, c[1] + half])

    # -- chips and descriptors --------------------------------------------------------------
    def face_chip(self, frame_bgr: np.ndarray, landmarks: np.ndarray | None = None) -> np.ndarray | None:
        """The aligned ``(chip_size, chip_size, 3)`` RGB face chip of a BGR frame, or None without a face.

        Parameters
        ----------
        frame_bgr : (h, w, 3) uint8 (or (h, w) grey)
        landmarks : (68, 2) float, optional
            The face's 68 iBUG landmarks (pixel centres at integers); they only
            place the box the 5-point predictor starts from, replacing the
            HOG detector. NaN landmarks mean no face.
        """
        frame = np.asarray(frame_bgr)
        if frame.ndim == 2:
            gray, rgb = frame, cv2.cvtColor(frame, cv2.COLOR_GRAY2RGB)
        else:
            gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        box = self.detect(gray) if landmarks is None else self.box_from_landmarks(landmarks)
        if box is None:
            return None
        l, t, r, b = (int(round(v)) for v in box)
        shape = self._predictor5(gray, self._dlib.rectangle(l, t, r, b))
        return self._dlib.get_face_chip(np.ascontiguousarray(rgb), shape, size=self.chip_size,
                                        padding=self.padding)

    def embed_chip(self, chip_rgb: np.ndarray) -> np.ndarray:
        """The (128,) descriptor of an aligned RGB face chip."""
        return np.array(self._model.compute_face_descriptor(np.ascontiguousarray(chip_rgb)), dtype=np.float64)

    def embed(self, frame_bgr: np.ndarray, landmarks: np.ndarray | None = None) -> np.ndarray | None:
        """The (128,) float descriptor of the frame's face, or None when it has no face.

        See :meth:`face_chip` for the parameters.
        """
        chip = self.face_chip(frame_bgr, landmarks)
        return None if chip is None else self.embed_chip(chip)


def embed_frames(frames: Iterable[np.ndarray], *, embedder: FaceEmbedder | None = None, landmarks=None,
                 progress=None) -> np.ndarray:
    """Face descriptors of frames: (T, 128) float, a NaN row for a frame without a face.

    Parameters
    ----------
    frames : iterable of (h, w, 3) uint8
        BGR frames, e.g. ``(f for _, f in open_frames(path).frames())``.
    embedder : FaceEmbedder, optional
        Reused when given (loading the models takes about a second).
    landmarks : (T, 68, 2) float or sequence of (68, 2) | None, optional
        Per-frame landmarks that replace the face detector (see
        :meth:`FaceEmbedder.face_chip`); a frame whose landmarks are None or
        NaN counts as a frame without a face.
    progress : callable, optional
        Called once per frame.
    """
    embedder = embedder or FaceEmbedder()
    out: list[np.ndarray] = []
    none = np.full(128, math.nan)
    for i, frame in enumerate(frames):
        if landmarks is None:
            e = embedder.embed(frame)
        else:
            if i >= len(landmarks):
                raise ValueError(f"landmarks has {len(landmarks)} frames, the frames go on past that")
            p = landmarks[i]
            e = None if p is None or not np.all(np.isfinite(p)) else embedder.embed(frame, p)
        out.append(none if e is None else e)
        if progress is not None:
            progress()
    if landmarks is not None and len(out) != len(landmarks):
        raise ValueError(f"landmarks has {len(landmarks)} frames, the frames {len(out)}")
    return np.array(out, dtype=np.float64).reshape(-1, 128)


def content_distance(frames: Iterable[np.ndarray], *, embedder: FaceEmbedder | None = None,
                     landmarks=None, progress=None) -> np.ndarray:
    """Content Distance curve: L2 distance of each frame's face descriptor to the first frame's.

    Parameters: those of :func:`embed_frames`.

    Returns
    -------
    (T,) float
        ``curve[0] == 0`` when the first frame has a face; NaN at frames
        without a face (everywhere when the first frame has none).
    """
    E = embed_frames(frames, embedder=embedder, landmarks=landmarks, progress=progress)
    return distance_curve(E)


def distance_curve(E: np.ndarray) -> np.ndarray:
    """(T,) L2 distance of each descriptor row of ``E`` (T, 128) to the first row; NaN rows give NaN."""
    if not len(E):
        return np.zeros(0)
    return np.linalg.norm(E - E[0], axis=1)


def summarize(curve: np.ndarray) -> dict:
    """Mean and max over the frames after the first that have a face, and counts."""
    c = np.asarray(curve, dtype=np.float64)
    rest = c[1:][np.isfinite(c[1:])]
    return {"frames": int(c.size), "without_face": int(np.sum(~np.isfinite(c))),
            "mean": float(rest.mean()) if rest.size else math.nan,
            "max": float(rest.max()) if rest.size else math.nan}


# -- output -------------------------------------------------------------------------------------

#: Matplotlib's "tab10" colours, BGR.
_PALETTE = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
            (75, 86, 140), (194, 119, 227), (127, 127, 127), (34, 189, 188), (207, 190, 23)]
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _nice_ticks(hi: float, n: int = 6) -> np.ndarray:
    """Ticks 0, step, 2 step, ... up to the first one >= ``hi``; a 1-2-2.5-5 step, about ``n`` ticks."""
    hi = max(float(hi), 1e-9)
    raw = hi / n
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw * (1 - 1e-9))
    return step * np.arange(math.ceil(hi / step - 1e-9) + 1)


def _fmt(v: float, step: float) -> str:
    """``v`` with as many decimals as the tick step needs."""
    digits = next(d for d in range(7) if abs(round(step, d) - step) <= 1e-9 * step or d == 6)
    return f"{v:.{digits}f}"


def _text(img, s, org, scale=0.5, color=(0, 0, 0), thickness=1, anchor="l"):
    """putText with horizontal anchor l/c/r and the vertical centre of the text at org[1]."""
    (tw, th), _ = cv2.getTextSize(s, _FONT, scale, thickness)
    x = {"l": org[0], "c": org[0] - tw // 2, "r": org[0] - tw}[anchor]
    cv2.putText(img, s, (int(x), int(org[1] + th // 2)), _FONT, scale, color, thickness, cv2.LINE_AA)


# Stays whole (about 95 lines): one matplotlib figure, panel by panel; split up, each piece would take the
# same axes, colours and data back as arguments.
def plot_curves(curves: Mapping[str, np.ndarray], *, size=(960, 540), title="Content distance",
                ylabel="L2 distance to frame 0", threshold: float | None = SAME_PERSON_THRESHOLD) -> np.ndarray:
    """Draw the curves as a BGR ``(h, w, 3)`` uint8 image with OpenCV: axes, ticks, grid, legend.

    NaN values (frames without a face) leave gaps; the legend counts them.
    ``threshold`` is drawn as a dashed line when it lies inside the y range.
    """
    W, H = size
    img = np.full((H, W, 3), 255, np.uint8)
    labels = list(curves)
    entries = []
    for k, lab in enumerate(labels):
        c = np.asarray(curves[lab], dtype=np.float64)
        n_nan = int(np.sum(~np.isfinite(c)))
        entries.append((lab + (f" ({n_nan} no face)" if n_nan else ""), _PALETTE[k % len(_PALETTE)]))
    legend_w = max([cv2.getTextSize(s, _FONT, 0.45, 1)[0][0] for s, _ in entries] + [0]) + 46
    x0, x1 = 80, W - 20 - legend_w
    y0, y1 = 46, H - 62  # top, bottom of the plot area
    n_max = max([len(np.asarray(c)) for c in curves.values()] + [2])
    finite = np.concatenate([np.asarray(c, dtype=np.float64).ravel() for c in curves.values()] + [np.zeros(0)])
    finite = finite[np.isfinite(finite)]
    top = float(finite.max()) * 1.08 if finite.size and finite.max() > 0 else 1.0
    yt = _nice_ticks(top)
    ymax = float(yt[-1])
    xmax = float(max(n_max - 1, 1))
    xt = _nice_ticks(xmax, 8)
    xt = xt[xt <= xmax + 1e-9]

    def X(v):
        return x0 + (x1 - x0) * np.asarray(v, dtype=np.float64) / xmax

    def Y(v):
        return y1 - (y1 - y0) * np.asarray(v, dtype=np.float64) / ymax

    # Grid, ticks and tick labels.
    ystep = float(yt[1] - yt[0]) if len(yt) > 1 else 1.0
    for v in yt:
        y = int(round(Y(v)))
        cv2.line(img, (x0, y), (x1, y), (230, 230, 230), 1)
        cv2.line(img, (x0 - 5, y), (x0, y), (0, 0, 0), 1)
        _text(img, _fmt(v, ystep), (x0 - 9, y), 0.45, anchor="r")
    xstep = float(xt[1] - xt[0]) if len(xt) > 1 else 1.0
    for v in xt:
        x = int(round(X(v)))
        cv2.line(img, (x, y0), (x, y1), (230, 230, 230), 1)
        cv2.line(img, (x, y1), (x, y1 + 5), (0, 0, 0), 1)
        _text(img, _fmt(v, xstep), (x, y1 + 16), 0.45, anchor="c")
    if threshold is not None and 0 < threshold <= ymax:
        y = int(round(Y(threshold)))
        for xs in range(x0, x1, 12):
            cv2.line(img, (xs, y), (min(xs + 6, x1), y), (110, 110, 110), 1, cv2.LINE_AA)

    # Curves: one polyline per run of finite values, a dot for an isolated value.
    for (lab, color), c in zip(entries, curves.values()):
        c = np.asarray(c, dtype=np.float64)
        ok = np.isfinite(c)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            continue
        runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        for run in runs:
            pts = np.stack([X(run), Y(c[run])], 1)
            if len(run) == 1:
                cv2.circle(img, tuple(int(round(v)) for v in pts[0]), 3, color, -1, cv2.LINE_AA)
            else:
                cv2.polylines(img, [np.round(pts * 16).astype(np.int32)], False, color, 2, cv2.LINE_AA, shift=4)

    if threshold is not None and 0 < threshold <= ymax:  # its label on top of the curves
        label = f"same-person threshold {threshold:g}"
        (tw, th), _ = cv2.getTextSize(label, _FONT, 0.4, 1)
        y = int(round(Y(threshold))) - 10
        cv2.rectangle(img, (x1 - tw - 8, y - th // 2 - 3), (x1 - 1, y + th // 2 + 3), (255, 255, 255), -1)
        _text(img, label, (x1 - 4, y), 0.4, (90, 90, 90), anchor="r")

    # Axes box, title, axis labels.
    cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
    _text(img, title, ((x0 + x1) // 2, 22), 0.65, thickness=2, anchor="c")
    _text(img, "frame", ((x0 + x1) // 2, H - 18), 0.55, anchor="c")
    (tw, th), _ = cv2.getTextSize(ylabel, _FONT, 0.55, 1)
    lab_img = np.full((th + 10, tw + 4, 3), 255, np.uint8)
    cv2.putText(lab_img, ylabel, (2, th + 3), _FONT, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    lab_img = cv2.rotate(lab_img, cv2.ROTATE_90_COUNTERCLOCKWISE)
    ly = max(0, (y0 + y1) // 2 - lab_img.shape[0] // 2)
    lab_img = lab_img[: H - ly]
    img[ly:ly + lab_img.shape[0], 8:8 + lab_img.shape[1]] = np.minimum(
        img[ly:ly + lab_img.shape[0], 8:8 + lab_img.shape[1]], lab_img)

    # Legend to the right of the plot area.
    lx, ly = x1 + 14, y0 + 4
    if entries:
        cv2.rectangle(img, (lx - 6, ly - 4), (W - 8, ly + 22 * len(entries) + 2), (160, 160, 160), 1)
    for k, (s, color) in enumerate(entries):
        y = ly + 10 + 22 * k
        cv2.line(img, (lx, y), (lx + 24, y), color, 3, cv2.LINE_AA)
        _text(img, s, (lx + 32, y), 0.45)
    return img


def write_curves(curves: Mapping[str, np.ndarray], png_path, csv_path) -> None:
    """Write the curves as a CSV table and a PNG plot, each atomically.

    The CSV has a ``frame`` column and one column per label (in the mapping's
    order); ``nan`` marks a frame without a face, an empty cell a frame past
    the end of a shorter curve.
    """
    labels = list(curves)
    arrays = [np.asarray(curves[k], dtype=np.float64).ravel() for k in labels]
    n = max([a.size for a in arrays] + [0])
    with atomic_path(csv_path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["frame", *labels])
            for i in range(n):
                w.writerow([i, *(("" if i >= a.size else "nan" if not np.isfinite(a[i]) else f"{a[i]:.6f}")
                                 for a in arrays)])
    img = plot_curves(curves)
    with atomic_path(png_path) as tmp:
        if not cv2.imwrite(str(tmp), img):
            raise InputFileError(png_path, "cannot write an image of this type (use .png)")


# -- command line -------------------------------------------------------------------------------

from workbench.core.io import frame_range  # noqa: E402  (the command line only)

def cmd_content_distance(args) -> int:
    """``workbench evaluate content-distance``: curves of one or more videos, plot and CSV."""
    from tqdm import tqdm

    from workbench.video.io import open_frames

    videos = [Path(v) for v in args.videos]
    if args.labels is not None and len(args.labels) != len(videos):
        raise WorkbenchError(f"--labels names {len(args.labels)} labels for {len(videos)} videos")
    labels = list(args.labels) if args.labels else [v.stem for v in videos]
    if len(set(labels)) < len(labels):
        if args.labels:
            raise WorkbenchError(f"--labels are not distinct: {' '.join(labels)}")
        labels = [str(v) for v in videos]
    sources = [open_frames(v) for v in videos]  # fail on a bad file before any work
    start, stop = args.frames if args.frames else (0, None)
    embedder = FaceEmbedder()
    curves = {}
    for lab, src in zip(labels, sources):
        end = src.frame_count if stop is None else min(stop, src.frame_count)
        bar = tqdm(total=max(end - start, 0), desc=lab, unit="frame", dynamic_ncols=True, file=sys.stderr,
                   disable=None)
        try:
            curves[lab] = content_distance((f for _, f in src.frames(start, end)), embedder=embedder,
                                           progress=bar.update)
        finally:
            bar.close()
    png = Path(args.output)
    csv_path = Path(args.csv) if args.csv else png.with_suffix(".csv")
    write_curves(curves, png, csv_path)
    print(f"wrote {png} and {csv_path}")
    width = max(len(s) for s in labels + ["label"])
    print(f"{'label':<{width}}  frames  mean distance  max distance  without a face")
    for lab, c in curves.items():
        s = summarize(c)
        print(f"{lab:<{width}}  {s['frames']:>6}  {s['mean']:>13.4f}  {s['max']:>12.4f}  {s['without_face']:>14}")
        if c.size and not np.isfinite(c[0]):
            print(f"  {lab}: the first frame has no face, so the curve is undefined")
    print(f"(mean and max over the frames after the first that have a face; "
          f"{SAME_PERSON_THRESHOLD} is dlib's same-person threshold)")
    return 0


def add_evaluate_command(sub) -> None:
    """Register ``workbench evaluate content-distance`` on the sub-parsers object ``sub``."""
    e = sub.add_parser("evaluate", help="evaluation metrics of (edited) videos")
    esub = e.add_subparsers(dest="evaluate_command", required=True)
    c = esub.add_parser("content-distance",
                        help="identity-embedding distance of every frame to the first (paper sec. 9.3)",
                        description="Content Distance: L2 distance of each frame's dlib face descriptor "
                                    "to the first frame's; a lower curve is a more consistent video.")
    c.add_argument("videos", nargs="+", metavar="VIDEO", help="video (or image) files")
    c.add_argument("--labels", nargs="+", metavar="LABEL", help="one label per video (default: file names)")
    c.add_argument("-o", "--output", required=True, help="plot to write (.png)")
    c.add_argument("--csv", help="table to write (default: the plot's name with .csv)")
    c.add_argument("--frames", type=frame_range,
                   help="frame range start:stop, or N for the first N frames (the curve's reference "
                        "is the range's first frame)")
    c.set_defaults(func=cmd_content_distance, io=(("videos",), ("output", "csv")))
