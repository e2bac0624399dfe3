"""The README's main job: `workbench demo` on the shared video, end to end."""

from __future__ import annotations

import json

import numpy as np

from workbench.cli import main
from workbench.video.io import open_frames


def test_demo_writes_every_output(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "frames fitted: 216/216" in text and "stroke 5: rejected" in text
    for name in ("d18.perf.npz", "d18.overlay.mp4", "d18.overlay_40.png", "d18.edit.json", "d18.sketch_40.png",
                 "d18.identity_edit.npz", "d18.edited_mesh.mp4", "d18.edited_mesh_140.png", "d18_edited.mp4",
                 "d18_side_by_side.mp4", "d18_compare.png"):
        assert (out / name).stat().st_size > 1000, name
    assert open_frames(out / "d18.edited_mesh.mp4").frame_count == 216
    edited = open_frames(out / "d18_edited.mp4")
    assert (edited.frame_count, edited.width, edited.height, edited.fps) == (216, 480, 480, 30.0)
    assert open_frames(out / "d18_side_by_side.mp4").width == 960
    edit = json.loads((out / "d18.edit.json").read_text())
    assert [m["group"] for m in edit["mapping"]] == ["upper_outer_lip", "lower_outer_lip", "right_eyebrow",
                                                    "left_lower_eyelid", "left_upper_eyelid", None]
    with np.load(out / "d18.identity_edit.npz") as z:
        meta = json.loads(str(z["meta"]))
        assert meta["residual_px_edited"] < 0.5
