"""Teaching and debugging views of the window's Teaching menu (each one window away).

* the HMM's emission probabilities P(S_k | G_j) of the current strokes, with the Viterbi path
  (:mod:`workbench.sketch.mapping`, eqs. 4-6);
* the current frame's isomap, the video's mean isomap and the hole mask (texels never seen);
* the expression coefficients e_t over time, the current frame marked (click to go there).

The D_t residual vectors, the displacement heat map and the background control points are
overlays of the frame and mesh views (see :mod:`workbench.gui.app`).
"""

from __future__ import annotations

import numpy as np
from qtpy.QtWidgets import QDialog, QLabel, QVBoxLayout

from workbench.gui.views import ImageView


def hmm_tables(session) -> dict | None:
    """Emissions, distances and the Viterbi path of the current strokes, as the HMM matcher computes them.

    Returns
    -------
    dict or None
        ``P`` (K, G) emissions, ``D`` (K, G) distances (face units), ``path`` (K,) group or -1 for a
        rejected stroke, ``groups`` names; None without strokes on a fitted frame.
    """
    from workbench.sketch.keypoints import face_frame, normalise
    from workbench.sketch.mapping import distance_matrix, emission

    sk = session.sketch
    if not sk.strokes or not session.perf.valid[sk.frame]:
        return None
    L = session.perf.landmarks[sk.frame]
    origin, scale = face_frame(L)
    G = [normalise(L, origin, scale)[idx] for idx in session.groups.indices]
    usable = np.array([not s.problem for s in sk.strokes])
    strokes = [normalise(s.points, origin, scale) if not s.problem else s.points for s in sk.strokes]
    D, _ = distance_matrix(strokes, G, usable)
    P = emission(D, session.params.sigma)
    path = np.array([-1 if m.group is None else m.group for m in session.mapping.matches]) \
        if session.mapping is not None else np.full(len(strokes), -1)
    return {"P": P, "D": D, "path": path, "groups": session.groups.names}


class _PlotDialog(QDialog):
    """A dialog holding one matplotlib figure (Qt backend through qtpy's binding)."""

    def __init__(self, parent, title: str):
        super().__init__(parent)
        from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
        from matplotlib.figure import Figure

        self.setWindowTitle(title)
        self.figure = Figure(figsize=(7, 4), layout="constrained")
        self.canvas = FigureCanvasQTAgg(self.figure)
        lay = QVBoxLayout(self)
        self.caption = QLabel("")
        self.caption.setWordWrap(True)
        self.caption.setMinimumHeight(40)  # two lines, whatever the figure asks for
        lay.addWidget(self.canvas, 1)
        lay.addWidget(self.caption)
        self.resize(780, 520)


class TeachingViews:
    """Opens and refreshes the teaching dialogs of one window."""

    def __init__(self, window):
        self.window = window
        self.dialogs: dict = {}
        window.sessionChanged.connect(self.refresh)

    def _dialog(self, key: str, title: str) -> _PlotDialog:
        d = self.dialogs.get(key)
        if d is None:
            d = self.dialogs[key] = _PlotDialog(self.window, title)
        d.show()
        d.raise_()
        return d

    def refresh(self) -> None:
        for key, fn in (("hmm", self.show_hmm), ("expr", self.show_expressions), ("iso", self.show_isomaps)):
            if key in self.dialogs and self.dialogs[key].isVisible():
                fn()

    # -- HMM -----------------------------------------------------------------------------------

    def show_hmm(self) -> _PlotDialog:
        s = self.window.session
        d = self._dialog("hmm", "HMM: emission probabilities and Viterbi path")
        d.figure.clear()
        ax = d.figure.add_subplot(111)
        tab = hmm_tables(s) if s is not None else None
        if tab is None:
            ax.text(0.5, 0.5, "draw strokes on a fitted frame", ha="center", va="center")
            ax.set_axis_off()
        else:
            P, path = tab["P"], tab["path"]
            im = ax.imshow(P.T, aspect="auto", cmap="viridis", vmin=0, vmax=1, interpolation="nearest")
            ax.set_yticks(range(len(tab["groups"])), tab["groups"], fontsize=7)
            ax.set_xticks(range(len(P)), [f"stroke {k}" for k in range(len(P))], fontsize=7)
            ok = path >= 0
            ax.plot(np.flatnonzero(ok), path[ok], "o-", color="red", label="Viterbi path")
            ax.plot(np.flatnonzero(~ok), np.zeros((~ok).sum()) - 0.5, "x", color="grey", label="rejected")
            ax.legend(loc="upper right", fontsize=7)
            d.figure.colorbar(im, ax=ax, label="emission P(S|G) (eq. 5)")
            d.caption.setText(f"sigma = {s.params.sigma:g} face units: an emission is 0 beyond 3 sigma. "
                              "The path follows the emissions and the transitions (related groups x2).")
        d.canvas.draw_idle()
        return d

    # -- expressions ---------------------------------------------------------------------------

    def show_expressions(self) -> _PlotDialog:
        s = self.window.session
        d = self._dialog("expr", "Expression coefficients over time")
        d.figure.clear()
        ax = d.figure.add_subplot(111)
        if s is not None:
            e = np.where(s.perf.valid[:, None], s.perf.expression, np.nan)
            names = s.perf.meta.get("expression_names") or [f"e{k}" for k in range(e.shape[1])]
            order = np.argsort(-np.nanmax(np.abs(e), axis=0))
            for k in order[:8]:  # the most active shapes (the rest is clutter)
                ax.plot(e[:, k], lw=1.2, label=names[k] if k < len(names) else f"e{k}")
            ax.axvline(s.frame, color="black", lw=1, ls="--")
            ax.set_xlabel("frame")
            ax.set_ylabel("coefficient")
            ax.legend(fontsize=7, ncol=2)
            d.caption.setText("The eight most active expression coefficients e_t; the dashed line is the "
                              "current frame. Click the plot to go to a frame.")
            if not getattr(d, "_click", None):
                d._click = d.canvas.mpl_connect("button_press_event", self._expr_clicked)
        d.canvas.draw_idle()
        return d

    def _expr_clicked(self, event) -> None:
        if event.xdata is not None:
            self.window.set_frame(int(round(event.xdata)))
            self.show_expressions()

    # -- isomaps -------------------------------------------------------------------------------

    def isomap_picture(self) -> np.ndarray | None:
        """The current frame's isomap | the mean isomap | the hole mask (white = never seen), BGR."""
        from workbench.render.isomap import extract_isomap

        w = self.window
        s = w.session
        if s is None or s.mean_isomap is None or not s.perf.valid[s.frame]:
            return None
        mean, seen = s.mean_isomap
        size = mean.shape[0]
        X = s.perf.camera_vertices(s.frame)
        iso, mask = extract_isomap(w.composer.frame(s.frame), X, s.perf.project(X), s.perf.triangles,
                                   s.model.texcoords, size)
        iso = np.where(mask[..., None], np.clip(iso, 0, 255), 0).astype(np.uint8)
        holes = np.repeat((~seen[..., None]).astype(np.uint8) * 255, 3, axis=2)
        gap = np.full((size, 4, 3), 128, np.uint8)
        return np.hstack([iso, gap, np.clip(mean, 0, 255).astype(np.uint8), gap, holes])

    def show_isomaps(self) -> QDialog:
        d = self.dialogs.get("iso")
        if d is None:
            d = self.dialogs["iso"] = QDialog(self.window)
            d.setWindowTitle("Isomaps: this frame | mean | hole mask")
            lay = QVBoxLayout(d)
            d.view = ImageView(d)
            d.view.drawing_enabled = False
            d.caption = QLabel("")
            lay.addWidget(d.view, 1)
            lay.addWidget(d.caption)
            d.resize(900, 360)
        pic = self.isomap_picture()
        if pic is None:
            d.caption.setText("needs a fitted frame and the mean isomap (it is computed after the first apply)")
        else:
            d.view.set_image(pic)
            s = self.window.session
            d.caption.setText(f"frame {s.frame}: visible texels only | mean over up to 60 frames, weighted by "
                              f"how frontally each texel was seen | texels never seen (filled from neighbours), "
                              f"{100 * (~s.mean_isomap[1]).mean():.1f} %")
        d.show()
        d.raise_()
        return d
