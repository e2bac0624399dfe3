"""``workbench export``: a fitted (and edited) performance for Blender, USD tools, ParaView or pandas."""

from __future__ import annotations

from workbench.core.io import frame_range


def cmd_export(args) -> int:
    from workbench.core.io import check_outputs, file_checksum
    from workbench.export import export, outputs_of
    from workbench.fitting.performance import load_performance
    from workbench.model.sfm import load_model

    # Before the work: the files it writes beside the output (a USD's texture) are no input, and can be
    # written, as the command line's pre-flight has checked for the output itself; an unknown extension stops here.
    check_outputs(outputs_of(args.output, texture=not args.no_texture)[1:],
                  [p for p in (args.performance, args.edit, args.video) if p])
    model = load_model()
    perf = load_performance(args.performance, model_checksum=model.checksum)
    edit = None
    if args.edit:
        from workbench.transfer.identity_edit import load_identity_edit

        edit = load_identity_edit(args.edit, performance_checksum=file_checksum(args.performance), model=model)
    s = export(perf, args.output, edit=edit, frames=args.frames, unit=args.unit, texture=not args.no_texture,
               video=args.video, texcoords=model.texcoords, force=args.force)
    first = perf.first_frame
    lo = first if args.frames is None else args.frames[0]
    print(f"wrote {args.output}: frames {lo}-{lo + s.frames - 1} at {perf.meta.get('fps') or 25:g} fps, unit {args.unit}"
          + (f", {s.shapes} blend shapes" if s.shapes else "") + (f", texture: {s.texture}" if s.texture else ""))
    for extra in s.extra_files:
        print(f"  and {extra}")
    if s.invalid_frames:
        shown = ", ".join(str(f) for f in s.invalid_frames[:10]) + (" ..." if len(s.invalid_frames) > 10 else "")
        print(f"  {len(s.invalid_frames)} frames were not fitted ({shown}): "
              + ("they are marked (valid 0, empty values)" if s.format in (".csv", ".json")
                 else "they hold the previous fitted frame's pose and expression, and are listed in the file"))
    if edit is not None and s.edit_weight0_error > 0:
        print(f"  the identity_edit shape at weight 0 gives the fit within {s.edit_weight0_error:.2f} mm (the "
              f"expressions are those carried over to the edited face)")
    return 0


def add_commands(sub) -> None:
    """Register ``export`` on the ``workbench`` sub-parser ``sub``."""
    from workbench.export import FORMATS, UNITS

    x = sub.add_parser("export", help="a Performance (and identity edit) as .glb, .usd(a|c), .vtkhdf, .csv or "
                                      ".json (docs/export.md)")
    x.add_argument("performance", help="Performance file (.npz)")
    x.add_argument("-o", "--output", required=True,
                   help="output file; its extension picks the format: " + ", ".join(FORMATS))
    x.add_argument("--edit", help="identity-edit file: the identity_edit blend shape, at weight 1")
    x.add_argument("--frames", type=frame_range, help="video frames A:B (default all the Performance covers)")
    x.add_argument("--unit", default="mm", choices=tuple(UNITS), help="length unit in the file (default mm)")
    x.add_argument("--no-texture", action="store_true", help="no mean-isomap texture (it needs the video)")
    x.add_argument("--video", help="the video, for the texture (default the one the Performance names)")
    x.add_argument("--force", action="store_true", help="use a video that is not the Performance's own footage")
    x.set_defaults(func=cmd_export, io=(("performance", "edit", "video"), ("output",)))
