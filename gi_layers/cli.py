"""``gilayers`` command line: scripted renders and Cycles references.

The same code runs with Blender as a Python module (``scripts/gilayers``) and inside a
Blender binary (``blender -b FILE.blend -P scripts/gilayers.py -- render ...``, where the
open file is the scene unless ``--blend``/``--demo`` is given). Every argument is
checked, and an OpenGL context made for the commands that need one, before any scene
is loaded or anything rendered; a refusal is one line ``gilayers: error: ...`` and exit
status 2. Nothing is written unless the whole render succeeded.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .core import gl, output_files
from .core.errors import GILayersError
from .core.params import PRESET_NAMES, describe_settings, validate

EXIT_USER_ERROR = 2


def _error_line(message: str) -> str:
    """``message`` as the one line a refusal prints."""
    return "gilayers: error: " + " ".join(line.strip() for line in str(message).splitlines() if line.strip())


class _Parser(argparse.ArgumentParser):
    """argparse's parser, refusing bad arguments with one line instead of the usage
    block (``--help`` shows that). Subcommand parsers are made of the same class."""

    def error(self, message: str):
        self.exit(EXIT_USER_ERROR, _error_line(message) + "\n")


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"resolution must be at least 1x1, got {text!r}")
    return w, h


def _layers(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list of layer names")
    return names


def _setting(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key.strip(), value.strip()


def _scene_options(p: argparse.ArgumentParser) -> None:
    source = p.add_mutually_exclusive_group()
    source.add_argument("--blend", type=Path, help=".blend file to render")
    source.add_argument("--demo", help="a built-in scene (see 'gilayers demos')")
    p.add_argument("--scene", help="scene name in the .blend (default: the active one)")
    p.add_argument("--view-layer", help="view layer (default: the active one)")
    p.add_argument("--frame", type=int, help="frame to render (default: the current frame)")
    p.add_argument("--resolution", type=_resolution, help="override the output size, WIDTHxHEIGHT pixels")
    p.add_argument("--out", type=Path, required=True, help="multilayer EXR to write")
    p.add_argument("--report", type=Path, help="JSON report (default: beside --out, .json)")


# Subcommands that are development tools, not the extension's: they live in the
# repository's gilayers_dev package, which scripts/gilayers.py passes to main().
DEVELOPMENT_COMMANDS = ("bench",)


def parser(commands: dict | None = None) -> argparse.ArgumentParser:
    """The command line; ``commands`` adds subcommands, ``{name: (help, add_options, run)}``."""
    p = _Parser(prog="gilayers", description="AO/GI layers of a Blender scene, and Cycles references.")
    sub = p.add_subparsers(dest="command", required=True)
    render = sub.add_parser("render", help="render GI Layers' layers into a multilayer EXR")
    _scene_options(render)
    render.add_argument("--layers", type=_layers, default=["depth", "normal"], help="comma-separated layer names")
    render.add_argument("--set", dest="settings", action="append", type=_setting, default=[], metavar="KEY=VALUE",
                        help="a pass parameter, e.g. ao_ssao.samples=32 or ao_distance=0.5 (repeatable; see 'gilayers settings')")
    render.add_argument("--preset", choices=PRESET_NAMES, help="preset for every method (default: medium)")
    render.add_argument("--color", type=Path, metavar="FILE",
                        help="colour image (EXR or PNG) at the output size, for layers that modify it (color_darkened)")
    render.add_argument("--preview", type=Path, help="PNG preview (default: beside --out, .png)")
    render.add_argument("--no-preview", action="store_true", help="write no PNG preview")
    reference = sub.add_parser("reference", help="render Cycles' Depth, Normal and AO passes for comparison")
    _scene_options(reference)
    reference.add_argument("--samples", type=int, required=True, help="Cycles samples per pixel")
    reference.add_argument("--ao-distance", type=float, help="AO distance (default: the world's)")
    for name, (help_text, add_options, _) in (commands or {}).items():
        add_options(sub.add_parser(name, help=help_text))
    _bake_parser(sub)
    sub.add_parser("layers", help="list the layers GI Layers can make")
    sub.add_parser("settings", help="list every pass parameter, its default and its presets")
    sub.add_parser("demos", help="list the built-in scenes")
    return p


def _positive(kind):
    def parse(text):
        value = kind(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
        return value
    return parse


def _bake_parser(sub) -> None:
    from .core.bake.coverage import SHARED_TEXELS_LIMIT
    from .core.bake.denoise_settings import MAX_ITERATIONS, MODES as BAKE_DENOISE_MODES, reach as bake_reach

    bake = sub.add_parser("bake", help="bake ray-traced AO of objects into an image (UV) or a colour attribute")
    source = bake.add_mutually_exclusive_group(required=True)
    source.add_argument("--blend", type=Path, help=".blend file holding the objects")
    source.add_argument("--demo", help="a built-in scene (see 'gilayers demos')")
    bake.add_argument("--scene", help="scene name in the .blend (default: the active one)")
    bake.add_argument("--view-layer", help="view layer (default: the active one)")
    bake.add_argument("--frame", type=int, help="frame to bake (default: the current frame)")
    bake.add_argument("--object", dest="objects", action="append", required=True, metavar="NAME",
                      help="object to bake (repeatable: all share one image, or one each with {object} in --out)")
    target = bake.add_mutually_exclusive_group(required=True)
    target.add_argument("--size", type=_positive(int), help="bake into an NxN image through the UV map")
    target.add_argument("--target", choices=("vertex",), help="bake into a colour attribute instead (--out FILE.blend)")
    bake.add_argument("--out", type=Path, required=True,
                      help="image (.exr/.png) for UV bakes, .blend for vertex bakes; {object} is replaced by the name")
    bake.add_argument("--samples", type=_positive(int), default=128, help="AO rays per texel or vertex (default 128)")
    bake.add_argument("--distance", type=_positive(float), help="AO distance (default: the world's)")
    bake.add_argument("--margin", type=int, default=16, help="margin in texels around UV islands (default 16)")
    bake.add_argument("--margin-type", choices=("EXTEND", "ADJACENT_FACES"), default="EXTEND", help="as Blender's bake margin type")
    bake.add_argument("--uv-map", help="UV map to bake through (default: the active one)")
    bake.add_argument("--bits", type=int, help="EXR: 16 (half) or 32 (default); PNG: 8 or 16 (default)")
    bake.add_argument("--domain", choices=("POINT", "CORNER"), default="POINT", help="vertex bakes: per vertex or per face corner")
    bake.add_argument("--attribute", default="AO", help="vertex bakes: colour attribute name (default AO)")
    bake.add_argument("--seed", type=int, default=0, help="noise seed")
    bake.add_argument("--denoise", choices=BAKE_DENOISE_MODES, default="off",
                      help="off (the raw, unbiased estimate) or fast (edge-aware, across UV seams and never across "
                           "islands; the margin filled from the denoised texels; vertex bakes along the mesh)")
    bake.add_argument("--denoise-iterations", type=int, default=4,
                      help=f"fast denoiser: a-trous levels for images (4 reach {bake_reach(4)} texels), rings for vertices "
                           f"(1..{MAX_ITERATIONS}, default 4)")
    bake.add_argument("--allow-overlap", action="store_true",
                      help=f"bake stacked or mirrored UV layouts too (over {100 * SHARED_TEXELS_LIMIT:g}%% of the texels "
                           "covered by two faces; fewer are always baked, with a warning): each such texel from the "
                           "last face covering it")
    bake.add_argument("--report", type=Path, help="JSON report (default: beside --out, .json)")


def cmd_bake(args) -> int:
    from .core.bake.denoise_settings import check_denoise
    from .core.bake.image import check_image_path, write_image

    if args.margin < 0:
        raise GILayersError(f"--margin must be 0 or more, got {args.margin}")
    check_denoise(args.denoise, args.denoise_iterations)
    several = len(args.objects) > 1 and "{object}" in str(args.out)
    groups = [[name] for name in args.objects] if several else [args.objects]
    outs, reports = [], []
    for group in groups:
        out = Path(str(args.out).replace("{object}", group[0]))
        if args.target == "vertex":
            if len(group) > 1:
                raise GILayersError("a vertex bake writes one .blend: bake one object, or put {object} in --out")
            out = output_files.check_output_path(out, (".blend",))
        else:
            out = check_image_path(out, args.bits)
        report = args.report if args.report and not several else out.with_suffix(".json")
        if args.report and several:
            report = Path(str(args.report).replace("{object}", group[0]))
        outs.append(out)
        reports.append(output_files.check_output_path(report, (".json",)))
    args.resolution = None
    gl.probe()
    _load_scene(args)
    import bpy

    from .blender import bake

    for group, out, report_path in zip(groups, outs, reports, strict=True):
        if args.target == "vertex":
            result = bake.bake_vertices(group[0], args.samples, args.distance, domain=args.domain,
                                        attribute=args.attribute, seed=args.seed, denoise=args.denoise,
                                        denoise_iterations=args.denoise_iterations)
            with output_files.atomic_paths(out, report_path) as (blend_tmp, report_tmp):
                blend_tmp.unlink()  # Blender keeps a file it saves over as FILE.blend1: save into a free name
                bpy.ops.wm.save_as_mainfile(filepath=str(blend_tmp), copy=True, check_existing=False)
                output_files.write_json(report_tmp, {**result.report, "out": str(out)})
        else:
            result, image = bake.bake_uv(group, (args.size, args.size), args.samples, args.distance,
                                         uv_map=args.uv_map, margin=args.margin, margin_type=args.margin_type,
                                         seed=args.seed, allow_overlap=args.allow_overlap, denoise=args.denoise,
                                         denoise_iterations=args.denoise_iterations)
            with output_files.atomic_paths(out, report_path) as (image_tmp, report_tmp):
                write_image(image_tmp, result.rgba(), args.bits)
                output_files.write_json(report_tmp, {**result.report, "out": str(out), "image": image.name})
        for line in result.report.get("warnings", ()):
            print(f"gilayers: warning: {line} (listed in {report_path})", file=sys.stderr)
        print(f"wrote {out} (AO of {', '.join(group)}) in {result.report['total_seconds']:.2f} s")
    return 0


def _load_scene(args):
    """Open the requested scene (checked for existence first); returns (scene, view_layer)."""
    import bpy

    from .blender import scenes

    if args.blend is not None:
        if not args.blend.is_file():
            raise GILayersError(f".blend file {args.blend} does not exist")
        try:
            bpy.ops.wm.open_mainfile(filepath=str(args.blend.resolve()))
        except RuntimeError as exc:
            raise GILayersError(f"cannot open {args.blend}: {exc}") from exc
    elif args.demo is not None:
        scenes.build(args.demo)
    scene = bpy.context.scene
    if args.scene:
        scene = bpy.data.scenes.get(args.scene)
        if scene is None:
            raise GILayersError(f"no scene {args.scene!r}; the file has {', '.join(s.name for s in bpy.data.scenes)}")
    view_layer = bpy.context.view_layer if scene == bpy.context.scene else scene.view_layers[0]
    if args.view_layer:
        view_layer = scene.view_layers.get(args.view_layer)
        if view_layer is None:
            raise GILayersError(f"no view layer {args.view_layer!r} in scene {scene.name!r}")
    if args.frame is not None:
        scene.frame_set(args.frame)
    if args.resolution is not None:
        scene.render.resolution_x, scene.render.resolution_y = args.resolution
        scene.render.resolution_percentage = 100
    return scene, view_layer


def _output_paths(args, with_preview: bool):
    out = output_files.check_output_path(args.out)
    report = output_files.check_output_path(args.report or out.with_suffix(".json"), (".json",))
    preview = None
    if with_preview:
        preview = output_files.check_output_path(args.preview or out.with_suffix(".png"), (".png",))
    return out, report, preview


def cmd_render(args) -> int:
    from .core.passes import GRAPH
    from .core.preview import contact_sheet, write_png
    from .core.render import render_layers

    GRAPH.plan(args.layers, ("color",) if args.color else ())  # unknown layers, missing inputs fail first
    settings = dict(args.settings)
    if args.preset:
        settings["preset"] = args.preset
    validate(settings, GRAPH.passes)  # so do unknown settings and bad values
    out, report_path, preview = _output_paths(args, not args.no_preview)
    inputs = {"color": output_files.read_image(args.color)} if args.color else {}
    gl.probe()
    scene, view_layer = _load_scene(args)

    from .blender.extract import extract

    t0 = time.perf_counter()
    arrays = extract(scene, view_layer)
    extraction = time.perf_counter() - t0
    result = render_layers(arrays, args.layers, settings, inputs)
    channels = output_files.layer_channels(result.layers, result.specs, arrays.view_layer, arrays.blender_version)
    report = {**result.report, "extraction_seconds": extraction, "frame": scene.frame_current, "exr": str(out)}
    if "color" in report.get("inputs", {}):
        report["inputs"]["color"]["file"] = str(args.color)
    paths = [out, *([preview] if preview else []), report_path]  # the report last: it commits the set
    with output_files.atomic_paths(*paths) as temporaries:
        output_files.write_multilayer(temporaries[0], channels, {"scene": scene.name, "frame": scene.frame_current})
        if preview:
            write_png(temporaries[1], contact_sheet(result.layers))
        output_files.write_json(temporaries[-1], report)
    for line in report.get("warnings", ()):
        print(f"gilayers: warning: {line} (listed in {report_path})", file=sys.stderr)
    for choice in report.get("choices", {}).values():  # what a layer that picks its method picked, and why
        print(f"gilayers: {choice['line']}")
    print(f"wrote {out} ({', '.join(result.layers)}) in {report['total_seconds'] + extraction:.3f} s")
    return 0


def cmd_reference(args) -> int:
    from .blender.reference import REFERENCE_SPECS, render_reference

    out, report_path, _ = _output_paths(args, False)
    scene, view_layer = _load_scene(args)
    layers, report = render_reference(scene, view_layer, args.samples, args.ao_distance)
    channels = output_files.layer_channels(layers, REFERENCE_SPECS, view_layer.name)
    report["layers"] = {
        spec.name: {"channels": [f"{view_layer.name}.{spec.exr_pass}.{c}" for c in spec.channels]}
        for spec in REFERENCE_SPECS
    }
    report["frame"] = scene.frame_current
    with output_files.atomic_paths(out, report_path) as (exr_tmp, report_tmp):
        output_files.write_multilayer(exr_tmp, channels,
                                      {"scene": scene.name, "engine": "CYCLES", "samples": args.samples})
        output_files.write_json(report_tmp, report)
    print(f"wrote {out} (Cycles, {args.samples} samples) in {report['render_seconds']:.2f} s")
    return 0


def main(argv: list[str] | None = None, commands: dict | None = None) -> int:
    """Run the command line ``argv``; ``commands`` adds subcommands (``parser``)."""
    commands = commands or {}
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in DEVELOPMENT_COMMANDS and argv[0] not in commands:
        print(_error_line(f"'{argv[0]}' is a development tool, not part of the installed extension: "
                          f"run scripts/gilayers {argv[0]} from a GI Layers repository checkout"), file=sys.stderr)
        return EXIT_USER_ERROR
    try:
        args = parser(commands).parse_args(argv)
    except SystemExit as exc:  # a refused argument (one line printed), or --help
        return exc.code if isinstance(exc.code, int) else 0
    try:
        if args.command == "layers":
            from .core.render import available_layers

            for spec in available_layers().values():
                print(f"{spec.name:12s} {spec.description}")
            return 0
        if args.command == "settings":
            from .core.passes import GRAPH

            for key, line in describe_settings(GRAPH.passes):
                print(f"{key:28s} {line}")
            return 0
        if args.command == "demos":
            from .blender.scenes import SCENES

            for name, builder in SCENES.items():
                print(f"{name:16s} {builder.__doc__.strip().splitlines()[0]}")
            return 0
        if args.command == "render":
            return cmd_render(args)
        if args.command == "bake":
            return cmd_bake(args)
        if args.command in commands:
            return commands[args.command][2](args)
        return cmd_reference(args)
    except GILayersError as exc:
        print(_error_line(str(exc)), file=sys.stderr)
        return EXIT_USER_ERROR
