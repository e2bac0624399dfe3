"""``workbench sketch``, ``edit``, ``export-mesh``, ``render``, ``contours`` and ``refine``: the editing chain."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from workbench.cli.options import _progress, _view, plugin_option
from workbench.core.errors import WorkbenchError


def cmd_sketch(args) -> int:
    from workbench.api import map_strokes
    from workbench.fitting.performance import load_performance

    perf = load_performance(args.performance)
    edit = map_strokes(perf, args.strokes, args.frame, matcher=args.matcher, sigma=args.sigma, weight=args.weight,
                       performance_path=args.performance)
    t0 = edit.frame
    if not perf.trusted[t0]:
        print(f"warning: frame {t0}: {perf.untrusted_reason(t0)}; strokes may map to the wrong groups "
              f"(`workbench show {args.performance} --frame {t0}` shows the landmarks)", file=sys.stderr)
    names = edit.groups.names
    for k, m in enumerate(edit.matches):
        if m.group is None:
            dist = "" if not np.isfinite(m.distance) else f" d={m.distance:.3f}"
            print(f"stroke {k}: rejected ({m.reason}){dist}")
        else:
            ru = names[m.runner_up] if m.runner_up is not None else "-"
            print(f"stroke {k}: {names[m.group]:20s} d={m.distance:.3f}  P={m.probability:.3f}  runner-up {ru}")
    edit.save(args.output)
    moved = np.linalg.norm(edit.edited_landmarks - edit.landmarks, axis=1)
    print(f"wrote {args.output}: {int(edit.edited.sum())} landmarks edited, largest move {moved.max():.1f} px "
          f"(matcher {edit.matcher}, sigma {edit.sigma}, shape weight {edit.weight})")
    return 0


def cmd_edit(args) -> int:
    import time

    from workbench.core.io import file_checksum
    from workbench.fitting.performance import load_performance
    from workbench.model.sfm import load_model
    from workbench.sketch.sketch_edit import load_sketch_edit, map_strokes
    from workbench.transfer.identity_edit import edit_identity
    from workbench.transfer.solvers import TransferWeights

    perf = load_performance(args.performance)
    perf_sum = file_checksum(args.performance)
    if (args.sketch is None) == (args.strokes is None):
        raise WorkbenchError("give exactly one of --sketch EDIT.json or --strokes STROKES.json")
    if args.strokes:
        sketch = map_strokes(perf, args.strokes, args.frame, performance_path=args.performance)
        sketch_path = Path(args.output).with_suffix(".sketch.json")
        sketch.save(sketch_path)
        print(f"wrote {sketch_path}: {int(sketch.edited.sum())} landmarks edited")
    else:
        sketch_path = Path(args.sketch)
        sketch = load_sketch_edit(sketch_path, performance_checksum=perf_sum)
    model = load_model()
    t_start = time.perf_counter()
    edit = edit_identity(perf, sketch, model.boundary_loop, method=args.method,
                         weights=TransferWeights(smooth=args.ws, identity=args.wr, landmark=args.wl),
                         jaw_release_mm=args.jaw_release, transfer_expression=args.transfer_expressions,
                         meta={"performance_checksum": perf_sum, "performance": str(Path(args.performance).resolve()),
                               "sketch": str(sketch_path.resolve())})
    total = time.perf_counter() - t_start
    edit.save(args.output)
    tm, m = edit.meta["timings"], edit.meta
    print(f"constraints: {m['n_constraints']} ({m['n_edited_constraints']} edited), "
          f"fixed vertices {len(edit.fixed_vertices)}, released boundary vertices {len(m['released_boundary'])}")
    extra = f", precomputed response {1000 * tm['response_s']:.1f} ms" if "response_s" in tm else ""
    print(f"solver: {args.method}  assembly {1000 * tm['assemble_s']:.1f} ms, factorisation "
          f"{1000 * tm['factorise_s']:.1f} ms{extra}; per new set of targets: solve {1000 * tm['solve_s']:.2f} ms"
          f" (total {total:.2f} s)")
    print(f"landmark residual at frame {sketch.frame}: {m['residual_px_edited']:.3f} px (edited, off the boundary), "
          f"{m['residual_px_unedited']:.3f} px (unedited, groups that follow the edit included)")
    print(f"largest vertex displacement: {edit.displacement.max():.2f} mm")
    print(f"wrote {args.output}")
    return 0


def cmd_export_mesh(args) -> int:
    from workbench.core.io import check_performance, file_checksum
    from workbench.core.meshio import write_mesh
    from workbench.model.sfm import load_model
    from workbench.transfer.identity_edit import load_identity_edit

    edit = load_identity_edit(args.edit, model=load_model())
    V = edit.edited_identity_vertices if args.which == "edited" else edit.identity_vertices
    if args.frame is not None:
        from workbench.core.errors import InputFileError
        from workbench.fitting.performance import load_performance

        perf_path = args.performance or edit.meta.get("performance")
        if not perf_path:
            raise InputFileError(args.edit, "does not name its Performance file: give --performance with --frame")
        perf = load_performance(perf_path)
        # The edit must have been made for this Performance (the identity-edit format records its checksum).
        check_performance(edit.meta, file_checksum(perf_path), args.edit)
        if not 0 <= args.frame < perf.n_frames:
            raise InputFileError(perf_path, f"has no frame {args.frame} (it has {perf.n_frames})")
        V = perf.vertices(args.frame, V, edit.edited_expression_basis if args.which == "edited" else None)
    write_mesh(args.output, V, edit.triangles)
    print(f"wrote {args.output} ({args.which} identity" + (f", frame {args.frame})" if args.frame is not None
                                                           else ")"))
    return 0


def cmd_render(args) -> int:
    from workbench.fitting.performance import load_performance
    from workbench.model.sfm import load_model
    from workbench.render.compose import RenderSettings
    from workbench.render.video_render import render_video
    from workbench.core.io import file_checksum
    from workbench.transfer.identity_edit import load_identity_edit
    from workbench.video.io import open_frames

    src = open_frames(args.video)
    perf = load_performance(args.performance)
    model = load_model()
    edit = None
    if args.edit:
        edit = load_identity_edit(args.edit, performance_checksum=file_checksum(args.performance), model=model)
    bar = _progress(perf.n_frames, "rendering")
    summary = render_video(src, perf, args.output, texcoords=model.texcoords,
                           edit=edit, settings=RenderSettings(mode=args.mode), background=args.background,
                           method=args.method, lossless=args.lossless, progress=bar.update, force=args.force)
    bar.close()
    print(f"wrote {args.output}: {summary.frames} frames, {summary.edited} re-rendered, "
          f"{len(summary.passed_through)} passed through unedited")
    first = perf.first_frame
    if summary.frames < src.frame_count:
        print(f"  the Performance covers frames {first}-{first + perf.n_frames - 1} of the video's "
              f"{src.frame_count}: only those were written")
    for t, why in sorted(summary.passed_through.items())[:10]:
        print(f"  frame {t}: {why}")
    ms = summary.ms
    print(f"per frame: decode {ms['decode']:.1f} ms, background {ms['background']:.1f} ms, render "
          f"{ms['render']:.1f} ms, encode {ms['encode']:.1f} ms; hidden face pixels "
          f"{100 * summary.hidden_fraction:.2f} %")
    return 0


def cmd_contours(args) -> int:
    import time

    from workbench.contours.contourmap import render_png, write_json, write_svg
    from workbench.contours.drawing import extract_contours
    from workbench.contours.surface_lines import landmark_feature_chains
    from workbench.core.camera import Camera
    from workbench.model.sfm import load_model

    model = load_model()
    if args.mesh.endswith(".npz"):
        from workbench.transfer.identity_edit import load_identity_edit

        edit = load_identity_edit(args.mesh, model=model)
        V, F = (edit.identity_vertices if args.original else edit.edited_identity_vertices), edit.triangles
    else:
        from workbench.core.meshio import read_obj

        V, F = read_obj(args.mesh)
    view = args.view
    cam = Camera.look_at(V, view["yaw"], view["pitch"], args.size, args.size, orthographic=view["orthographic"])
    t0 = time.perf_counter()
    lines = extract_contours(V, F, cam, features=landmark_feature_chains(model) if len(V) == model.n_vertices
                             else None)
    ms = 1000 * (time.perf_counter() - t0)
    render_png(lines, args.size, args.size, args.output)
    if args.svg:
        write_svg(lines, args.size, args.size, args.svg)
    if args.json:
        write_json(lines, dict(view, camera=cam.to_dict()), args.size, args.size, args.json)
    kinds = {}
    for line in lines:
        kinds[line.kind] = kinds.get(line.kind, 0) + 1
    print(f"wrote {args.output}" + (f", {args.svg}" if args.svg else "") + (f", {args.json}" if args.json else ""))
    print(f"{len(lines)} polylines (" + ", ".join(f"{k} {n}" for k, n in sorted(kinds.items())) +
          f") in {ms:.0f} ms, view yaw {view['yaw']:g} pitch {view['pitch']:g}")
    return 0


def cmd_refine(args) -> int:
    from workbench.contours.drawing import extract_contours
    from workbench.contours.refinement import refine, undo_refinement
    from workbench.core.camera import Camera
    from workbench.core.io import read_json
    from workbench.transfer.identity_edit import load_identity_edit

    from workbench.model.sfm import load_model

    edit = load_identity_edit(args.edit, model=load_model())
    if args.undo:
        out = undo_refinement(edit)
    else:
        if not (args.erase and args.redraw):
            raise WorkbenchError("give --erase and --redraw (or --undo)")
        docs = {}
        for name, path in (("erase", args.erase), ("redraw", args.redraw)):
            docs[name] = read_json(path)
        stroke = np.asarray(docs["redraw"].get("points", []), dtype=float)
        view = args.view
        V = edit.edited_identity_vertices
        cam = Camera.look_at(V, view["yaw"], view["pitch"], args.size, args.size, orthographic=view["orthographic"])
        lines = extract_contours(V, edit.triangles, cam)
        out = refine(edit, cam, lines, docs["erase"], stroke)
    out.save(args.output)
    n = len(out.meta.get("refinements", []))
    moved = np.linalg.norm(out.edited_identity_vertices - edit.edited_identity_vertices, axis=1).max()
    print(f"wrote {args.output}: {n} refinement(s), {len(out.targets)} constraints, largest change {moved:.2f} mm, "
          f"constraint residual {out.meta['constraint_residual_mm']:.3f} mm")
    return 0


def add_commands(sub) -> None:
    """Register ``sketch``, ``edit``, ``render``, ``contours``, ``refine`` and ``export-mesh`` on the ``workbench`` sub-parser ``sub``."""
    k = sub.add_parser("sketch", help="map strokes drawn on a frame to landmark groups and deform them")
    k.add_argument("performance", help="Performance file (.npz)")
    k.add_argument("--strokes", required=True, help="stroke file (.json, docs/formats.md)")
    k.add_argument("--frame", type=int, help="frame the strokes were drawn on (default: the stroke file's)")
    k.add_argument("-o", "--output", required=True, help="edit file to write (.json)")
    plugin_option(k, "--matcher", "workbench.sketch_matchers", "hmm",
                  "sketch-matcher plugin: hmm (the paper's HMM, default), geometry, learned, or a third party's")
    k.add_argument("--sigma", type=float, help="emission width in outer-eye-corner distances (default 0.1)")
    k.add_argument("--weight", type=float, help="weight of the shape prior of eq. 7 (default 0.05)")
    k.set_defaults(func=cmd_sketch, io=(("performance", "strokes"), ("output",)))

    e = sub.add_parser("edit", help="transfer a sketch's landmark edit to the identity mesh (deformation transfer)")
    e.add_argument("performance", help="Performance file (.npz)")
    e.add_argument("--sketch", help="sketch-edit file from `workbench sketch` (.json)")
    e.add_argument("--strokes", help="stroke file (.json): runs the sketch step first")
    e.add_argument("--frame", type=int, help="with --strokes: the frame they were drawn on")
    e.add_argument("-o", "--output", required=True, help="identity-edit file to write (.npz)")
    plugin_option(e, "--method", "workbench.transfer_solvers", "dt",
                  "transfer-solver plugin: dt, the paper's deformation transfer (default); biharmonic, arap: libigl")
    e.add_argument("--ws", type=float, default=1.0, help="smoothness weight w_s (default 1)")
    e.add_argument("--wr", type=float, default=0.1, help="identity weight w_r (default 0.1)")
    e.add_argument("--wl", type=float, default=1.0, help="landmark weight w_l (default 1)")
    e.add_argument("--jaw-release", type=float, default=25.0,
                   help="mm around an edited jaw point within which the mask boundary may move (default 25)")
    e.add_argument("--transfer-expressions", action="store_true",
                   help="also carry the expression shapes over to the edited identity (off by default)")
    e.set_defaults(func=cmd_edit, io=(("performance", "sketch", "strokes"), ("output",)))

    r = sub.add_parser("render", help="render the edited face into every frame and write the edited video")
    r.add_argument("video", help="the video the Performance was fitted on")
    r.add_argument("performance", help="Performance file (.npz)")
    r.add_argument("edit", nargs="?", help="identity-edit file (.npz); without it the fit is re-rendered as is")
    r.add_argument("-o", "--output", required=True, help=".mp4 (H.264) or a folder (PNG sequence)")
    r.add_argument("--mode", default="direct", choices=("direct", "isomap"))
    r.add_argument("--background", default="warp", choices=("warp", "none"))
    plugin_option(r, "--method", "workbench.warpers_2d", "3d", extra=("3d",),
                  help="3d (ours, default) or a 2D-warper plugin: 2d-mls (the paper's 2D baseline), 2d-tps")
    r.add_argument("--lossless", action="store_true", help="bit-exact output (large files)")
    r.add_argument("--force", action="store_true",
                   help="render even if VIDEO is not the footage the Performance was fitted on (a warning)")
    r.set_defaults(func=cmd_render, io=(("video", "performance", "edit"), ("output",)))

    c = sub.add_parser("contours", help="line drawing of a mesh from a viewpoint: PNG, SVG and JSON contour maps")
    c.add_argument("mesh", help="identity-edit file (.npz; the edited identity) or a mesh (.obj)")
    c.add_argument("--view", type=_view, default=_view(""), help="yaw=DEG,pitch=DEG[,ortho] (default frontal)")
    c.add_argument("-o", "--output", required=True, help="PNG contour map")
    c.add_argument("--svg", help="also write an SVG")
    c.add_argument("--json", help="also write the JSON contour map (docs/formats.md)")
    c.add_argument("--size", type=int, default=800, help="image side in pixels (default 800)")
    c.add_argument("--original", action="store_true", help="with an edit file: the original identity")
    c.set_defaults(func=cmd_contours, io=(("mesh",), ("output", "svg", "json")))

    f2 = sub.add_parser("refine", help="erase a contour line in a view, redraw it, re-solve the identity")
    f2.add_argument("edit", help="identity-edit file (.npz)")
    f2.add_argument("--view", type=_view, default=_view(""), help="yaw=DEG,pitch=DEG[,ortho]")
    f2.add_argument("--erase", help='JSON: {"polygon": [[x, y], ...]} or {"stroke": [[x, y], ...], "width": px}')
    f2.add_argument("--redraw", help='JSON: {"points": [[x, y], ...]} in the view\'s pixels')
    f2.add_argument("--size", type=int, default=800, help="the view's image side (as in `workbench contours`)")
    f2.add_argument("--undo", action="store_true", help="remove the last refinement instead")
    f2.add_argument("-o", "--output", required=True, help="refined identity-edit file (.npz)")
    f2.set_defaults(func=cmd_refine, io=(("edit", "erase", "redraw"), ("output",)))

    x = sub.add_parser("export-mesh", help="write the original or edited identity (or one frame's mesh)")
    x.add_argument("edit", help="identity-edit file (.npz)")
    x.add_argument("-o", "--output", required=True, help=".obj or .ply")
    x.add_argument("--which", default="edited", choices=("edited", "original"))
    x.add_argument("--frame", type=int, help="the mesh of this frame (I + E_t, model space)")
    x.add_argument("--performance", help="Performance file for --frame (default: the one the edit names)")
    x.set_defaults(func=cmd_export_mesh, io=(("edit", "performance"), ("output",)))
