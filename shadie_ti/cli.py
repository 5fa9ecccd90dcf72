"""The `shadie` command: parse arguments, call the library, render diagnostics,
map them to exit codes (0 fine, 1 errors, 2 usage). Everything it does is
callable from Python. `shadie check` must not import Taichi.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .ast_types import CompileError, render_all
from .ast_types.nodes import Module
from .pipeline import ShaderFileError, compile
from .version import __version__

#: `shadie render` loads a quick kernel (`load(..., quick=True)`) for a picture of at most
#: this many pixels: its compile saves about 0.5 s for a shader of 4D cubic queries, and
#: its frame costs 12-15 % more, which at 512x512 is 0.1-0.25 s here (docs/compiled.md)
QUICK_PIXELS = 512 * 512

COMMANDS = ("check", "render", "view", "movie", "gallery", "compile", "sample-data", "info",
            "dvh")


def _parser() -> argparse.ArgumentParser:
    """The command line: `check`, `render` and `view` here, the rest in `_more_commands`."""
    parser = argparse.ArgumentParser(
        prog="shadie", description="Shadie-Ti: Python-syntax volume shaders on Taichi. "
                                   "`shadie FILE` opens the viewer (shadie view FILE).")
    parser.add_argument("--version", action="version", version=f"shadie {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    check = sub.add_parser("check", help="type-check shaders; diagnostics on stderr",
                           description="Type-check shader files. Exit 0 when fine (warnings "
                                       "allowed), 1 on errors, 2 on usage errors.")
    check.add_argument("files", nargs="+", metavar="FILE")
    check.add_argument("--json", action="store_true",
                       help="print declarations, result type and diagnostics as JSON on stdout")
    check.add_argument("--summary", action="store_true",
                       help="print each shader's declarations and result type on stdout")
    render = sub.add_parser("render", help="render one frame to PNG or EXR",
                            description="Render one frame offscreen. PNG is 8-bit and clamped; "
                                        "EXR keeps float32 RGBA, unclamped.")
    _shader_options(render, "image")
    render.add_argument("-o", "--output", required=True, metavar="OUT",
                        help="the image to write (.png or .exr)")
    _camera_options(render, "yaw")
    render.add_argument("--view", choices=("x", "y", "z", "-x", "-y", "-z"),
                        help="an orthographic view along an axis instead of the orbit camera")
    render.add_argument("--time", type=float, default=0.0, help="T, in seconds (default 0)")
    render.add_argument("--pan", type=_pair, default=(0.0, 0.0), metavar="X,Y",
                        help="move the orbit's centre along the image's right and up, scene "
                             "units (default 0,0)")
    render.add_argument("--background", type=_rgb, default=(0.0, 0.0, 0.0), metavar="R,G,B",
                        help="colour of rays that miss the box (default 0,0,0)")
    render.add_argument("--no-skip", action="store_true",
                        help="evaluate every sample: no empty-space skipping (the same image; "
                             "for comparison)")
    render.add_argument("--tiles", type=_positive, metavar="N",
                        help="render the image as N bands of rows (in parallel with --workers "
                             "or --scheduler) and stitch them: for large stills")
    _cluster_options(render)
    view = sub.add_parser("view", help="open the interactive viewer (also: shadie FILE)",
                          description="Open a window on the shader: drag to turn, right-drag "
                                      "to zoom, shift- or middle-drag to pan; the panel has the "
                                      "parameters; the file is watched and reloaded on save. "
                                      "docs/viewer.md has every key.")
    _shader_options(view, "window")
    view.add_argument("--time", type=float, default=0.0, help="T to start at, in seconds")
    view.add_argument("-p", "--progressive", action="store_true",
                      help="while the view moves, render one ray per 2x2 pixels (refined when "
                           "still)")
    view.add_argument("--one-process", action="store_true",
                      help="compile and render every shader in the viewer's own process (the "
                           "window does not answer while a saved shader compiles); by "
                           "default a save compiles in a render process while the view "
                           "keeps rendering")
    view.add_argument("--exr", action="store_true",
                      help="Return saves EXR (float RGBA) instead of PNG")
    _more_commands(sub)
    return parser


def _more_commands(sub) -> None:
    """`movie`, `gallery`, `compile`, `sample-data` and `info`."""
    movie = sub.add_parser("movie", help="render a 4D or orbit movie (MP4, GIF, frames)",
                           description="Render frame i at T = start + i / fps, optionally "
                                       "with a camera orbit or keyframes; MP4, GIF, or a folder "
                                       "of numbered frames, by the output's suffix. Finished "
                                       "frames are kept if the run is stopped: --resume "
                                       "finishes it. docs/movies.md")
    _shader_options(movie, "frame")
    movie.add_argument("-o", "--output", required=True, metavar="OUT",
                       help="OUT.mp4, OUT.gif, or a folder name for numbered PNG frames")
    movie.add_argument("--start", type=float, default=0.0, help="T of the first frame (default 0)")
    movie.add_argument("--duration", type=float, default=4.0,
                       help="seconds of T the movie covers (default 4)")
    movie.add_argument("--fps", type=float, default=10.0, help="frames per second (default 10)")
    movie.add_argument("--orbit", type=float, default=0.0, metavar="DEGREES",
                       help="turn the camera this far about the vertical over the movie")
    _camera_options(movie, "yaw at the start")
    movie.add_argument("--path", metavar="FILE.json",
                       help="camera keyframes with times, interpolated smoothly (docs/movies.md)")
    movie.add_argument("--exr", action="store_true",
                       help="a folder of EXR frames (float RGBA) instead of PNG")
    movie.add_argument("--resume", action="store_true",
                       help="finish an interrupted run: render only the missing frames")
    movie.add_argument("--no-skip", action="store_true", help="no empty-space skipping")
    _cluster_options(movie)
    gallery = sub.add_parser("gallery", help="render every shader to an HTML page",
                             description="Render every shader of a folder (the shipped "
                                         "ones by default) on the sample data, with a 4D "
                                         "movie of the dose shader, into OUT/index.html: "
                                         "each picture beside its source. Opens from disk.")
    gallery.add_argument("output", metavar="OUT", help="the folder to write (index.html, images/)")
    gallery.add_argument("--shaders", default="shaders", metavar="DIR",
                         help="the shaders to show (default: shaders)")
    gallery.add_argument("--data", default=None, metavar="DIR",
                         help="read the shaders' ../data/NAME datasets from DIR/NAME")
    gallery.add_argument("--size", type=_positive, default=384, metavar="N",
                         help="pictures of N x N pixels (default 384)")
    gallery.add_argument("--movie-size", type=_positive, default=256, metavar="N",
                         help="the movie's N x N pixels (default 256)")
    gallery.add_argument("--movie-seconds", type=float, default=4.0, metavar="S",
                         help="seconds of T in the movie (default 4: one breathing cycle)")
    gallery.add_argument("--no-movie", action="store_true", help="leave out the movie")
    gallery.add_argument("--arch", choices=("cpu", "cuda", "vulkan", "auto"), default="cpu")
    comp = sub.add_parser("compile", help="print the generated Taichi module",
                          description="Print (or write) the Taichi module a shader compiles to. "
                                      "It runs with `shadie render` like the shader itself.")
    comp.add_argument("file", metavar="FILE")
    comp.add_argument("-o", "--output", metavar="OUT.ti.py", help="write it here instead")
    sample = sub.add_parser("sample-data", help="write the demo datasets (phantoms)",
                            description="Write the deterministic demo phantoms: a head-and-neck "
                                        "CT, a 10-phase 4D thorax CT, its dose, an ITV mask and "
                                        "transfer-function PNGs.")
    sample.add_argument("folder", metavar="DIR")
    sample.add_argument("--small", action="store_true", help="tiny sizes, for tests")
    info = sub.add_parser("info", help="describe a data file or folder",
                          description="Format, shape, spacing, origin, orientation, frames, "
                                      "value range and memory of a dataset.")
    info.add_argument("paths", nargs="+", metavar="PATH")
    _dvh_command(sub)


def _dvh_command(sub) -> None:
    """`shadie dvh PATH`: dose-volume histograms (docs/data.md, "Plan evaluation")."""
    dvh = sub.add_parser("dvh", help="dose-volume histograms of a plan's structures",
                         description="The DVH of each ROI of an RT Structure Set under an RT "
                                     "Dose: volume, min, mean, max, D_x, V_d and the curves. "
                                     "PATH is an export folder (its structure set, plan dose, "
                                     "dose per phase and plan are found there) or an RT Dose "
                                     "(or a dose per phase: a folder of RT Doses, a 4D file).")
    dvh.add_argument("path", metavar="PATH", help="an export folder or an RT Dose")
    dvh.add_argument("--structures", metavar="RS.dcm", help="the RT Structure Set")
    dvh.add_argument("--roi", action="append", metavar="NAME",
                     help="an ROI by name or number (repeatable; default: every ROI)")
    out = dvh.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="print the JSON object (SPEC.md)")
    out.add_argument("--csv", action="store_true", help="print a CSV row per ROI and phase")
    dvh.add_argument("--plot", metavar="FILE", help="write the plot (PNG, SVG or PDF)")
    dvh.add_argument("--plan", metavar="RP.dcm", help="the RT Plan with the prescription")
    dvh.add_argument("--prescription", type=float, metavar="GY",
                     help="the prescription in Gy (instead of the plan's)")
    dvh.add_argument("--d", type=_numbers, default=None, metavar="X,...",
                     help="the D_x to report, %% of the volume (default 98,95,50,2)")
    dvh.add_argument("--v", type=_numbers, default=None, metavar="GY,...",
                     help="the V_d to report, Gy (default 5,10,20,30,40,50,60)")
    dvh.add_argument("--step", type=float, default=None, metavar="MM",
                     help="the sample step in mm (default: half the dose grid's, at most 1)")
    dvh.add_argument("--bin-width", type=float, default=None, metavar="GY",
                     help="the curves' bin width in Gy (default: about the top dose / 500)")
    dvh.add_argument("--arch", choices=("cpu", "cuda"), default="cpu",
                     help="where the kernel runs (default cpu; it adds float64 atomically, "
                          "which Vulkan cannot)")


def _numbers(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers such as 98,95,50, not {text!r}"
                                         ) from None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] not in COMMANDS and not argv[0].startswith("-"):
        argv.insert(0, "view")  # `shadie FILE` is `shadie view FILE`
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "info":
        return info_command(args.paths)
    if args.command == "dvh":
        return dvh_command(args)
    if args.command == "sample-data":
        from .volumes4d.sample_data import write_sample_data

        print(f"writing sample data to {args.folder}")
        write_sample_data(args.folder, small=args.small)
        return 0
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    if args.command == "render":
        return render_command(args, parser)
    if args.command == "view":
        return view_command(args, parser)
    if args.command == "movie":
        return movie_command(args, parser)
    if args.command == "gallery":
        return gallery_command(args)
    if args.command == "compile":
        return compile_command(args.file, args.output)
    return check_command(args.files, as_json=args.json, summary=args.summary)


def entry() -> None:
    """The `shadie` command and `python -m shadie_ti`: `main()`, then the process ends.

    Where the command started Taichi and left nothing running (no other thread, no child
    process of `multiprocessing`), Taichi's program is finalized here, which writes its
    offline cache, and the process ends at once (`os._exit`) with the streams flushed. The
    interpreter's own teardown (every module's objects, Taichi's and LLVM's) took 0.25-0.3
    s at the end of a `shadie render`, freeing memory the system frees anyway
    (docs/benchmarks.md, "Time to picture"). Otherwise, and for `main()` called from
    Python, the usual exit."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    if _taichi_program() is not None and _alone():
        import os

        try:
            _taichi_program().finalize()  # Taichi's offline cache is written here
        except Exception:  # noqa: BLE001 - Taichi's teardown will try again
            sys.exit(code)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def _taichi_program():
    """Taichi's running program in this process, or None."""
    taichi = sys.modules.get("taichi")
    try:
        return taichi.lang.impl.get_runtime().prog if taichi is not None else None
    except Exception:  # noqa: BLE001 - a Taichi we cannot ask: the usual exit
        return None


def _alone() -> bool:
    """No other thread runs and no child process of `multiprocessing` is alive."""
    import threading

    if threading.active_count() != 1:
        return False
    children = sys.modules.get("multiprocessing")
    return children is None or not children.active_children()


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH such as 512x512, not {text!r}") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"the size must be at least 1x1, not {text!r}")
    return w, h


def _shader_options(command: argparse.ArgumentParser, picture: str) -> None:
    """FILE and what every command that runs a shader takes: its `picture`'s size, the
    parameters, the datasets and the arch."""
    command.add_argument("file", metavar="FILE",
                         help="a shader (.py) or a compiled module (.ti.py)")
    command.add_argument("--size", type=_size, default=(512, 512), metavar="WxH",
                         help=f"{picture} size in pixels (default 512x512)")
    command.add_argument("--set", action="append", default=[], type=_assignment,
                         metavar="NAME=VALUE", help="set a parameter (repeatable)")
    command.add_argument("--data", action="append", default=[], type=_assignment,
                         metavar="NAME=PATH", help="read a dataset from PATH (repeatable)")
    command.add_argument("--arch", choices=("cpu", "cuda", "vulkan", "auto"), default="cpu",
                         help="where kernels run (default cpu; auto: CUDA, else Vulkan, "
                              "else CPU)")
    command.add_argument("--max-memory", type=_memory_size, metavar="SIZE",
                         help="device memory for the datasets (512M, 2G; on CUDA the GPU's "
                              "free memory by default): a 4D dataset that does not fit keeps "
                              "only the frames each picture reads there (docs/data.md)")


def _memory_size(text: str) -> int:
    from .runtime import parse_size

    try:
        return parse_size(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _camera_options(command: argparse.ArgumentParser, yaw: str) -> None:
    """The orbit camera: yaw, pitch, distance and field of view."""
    command.add_argument("--yaw", type=float, default=0.0,
                         help=f"degrees about +z: the camera's {yaw} (default 0)")
    command.add_argument("--pitch", type=float, default=0.0,
                         help="degrees above the horizon (default 0)")
    command.add_argument("--distance", type=float, default=None,
                         help="camera distance from the box centre, scene units (default: "
                              "the box fills 90 %% of the picture)")
    command.add_argument("--fov", type=float, default=None,
                         help="vertical field of view in degrees (default 40)")


def _cluster_options(command: argparse.ArgumentParser) -> None:
    group = command.add_mutually_exclusive_group()
    group.add_argument("--workers", type=_positive, metavar="N",
                       help="render in parallel on a local Dask cluster of N worker processes")
    group.add_argument("--scheduler", metavar="ADDRESS",
                       help="render on an existing Dask cluster (tcp://host:8786); workers "
                            "must see the shader and data at the same paths")


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, not {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, not {value}")
    return value


def _pair(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y such as 0.1,-0.05, not {text!r}") from None
    return x, y


def _rgb(text: str) -> tuple[float, float, float]:
    try:
        r, g, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected R,G,B such as 0,0,0.1, not {text!r}") from None
    return r, g, b


def _assignment(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, not {text!r}")
    return name.strip(), value.strip()


def _parse_value(text: str) -> object:
    """A --set value: a number, a comma-separated vector, true/false, or else the text
    itself (a transfer function's preset or file: `--set tf=points.json`; a parameter
    that is a number says so when it gets one)."""
    if text.lower() in ("true", "false", "yes", "no", "on", "off"):
        return text
    try:
        if "," in text:
            return [float(v) for v in text.split(",")]
        return float(text)
    except ValueError:
        return text


def _params(args: argparse.Namespace, parser: argparse.ArgumentParser) -> dict[str, object]:
    try:
        return {name: _parse_value(value) for name, value in args.set}
    except ValueError as err:
        parser.error(f"--set: {err}")


def _located(command: str, err: BaseException) -> str:
    """An error's line: as it is where it names its file (`PATH: error: ...`), else with
    `shadie COMMAND: error:` before it (only the CLI adds that)."""
    text = str(err)
    return text if ": error: " in text.split("\n", 1)[0] else f"shadie {command}: error: {text}"


def _reporting_errors(command: str, run) -> int:
    """Run `run()`, turning the user's mistakes into messages and exit codes: 1 for a
    shader, file or data that cannot be used, 2 for a value the shader cannot take."""
    import signal

    from .errors import ShadieError
    from .offline.movie import Interrupted

    def terminate(signum, frame):
        raise _Terminated()

    previous = signal.signal(signal.SIGTERM, terminate) if _main_thread() else None
    try:
        return run()
    except KeyboardInterrupt:  # Ctrl-C: between two kernel launches (they are bounded)
        print(f"shadie {command}: interrupted; nothing was written", file=sys.stderr)
        return 130
    except _Terminated:
        print(f"shadie {command}: terminated; nothing was written", file=sys.stderr)
        return 143
    except CompileError as err:
        print(render_all(err.diagnostics, err.source), file=sys.stderr)
        return 1
    except Interrupted as err:
        print(f"shadie {command}: {err}", file=sys.stderr)
        return 128 + err.signum
    except ShadieError as err:  # errors.py: the message, and the status it carries
        print(_located(command, err), file=sys.stderr)
        return err.exit_status
    except ValueError as err:  # a parameter or camera value the shader cannot take
        print(f"shadie {command}: error: {err}", file=sys.stderr)
        return 2
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class _Terminated(BaseException):
    """SIGTERM, raised where the command is (between two bounded kernel launches)."""


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def render_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    params = _params(args, parser)

    def run() -> int:
        from .runtime import DEFAULT_DISTANCE, DEFAULT_FOV, Frame, load

        width, height = args.size
        camera = dict(yaw=args.yaw, pitch=args.pitch, view=args.view, time=args.time,
                      distance=args.distance if args.distance is not None else DEFAULT_DISTANCE,
                      fov=args.fov if args.fov is not None else DEFAULT_FOV, pan=args.pan,
                      params=params, background=args.background)
        if args.workers or args.scheduler:
            from .offline.tiles import render_tiles

            rgba = render_tiles(args.file, dict(args.data), args.arch, not args.no_skip,
                                width, height, camera, args.tiles or 16,
                                workers=args.workers, scheduler=args.scheduler,
                                max_memory=args.max_memory)
            _report_not_finite(rgba, args.output)
            Frame(rgba).save(args.output)
            return 0
        # one picture up to 512x512: the kernel that compiles sooner (quick: a 4D query's
        # frames in a loop, 0.5 s less compile, a frame 12-15 % slower: docs/compiled.md)
        shader = load(args.file, arch=args.arch, datasets=dict(args.data), skip=not args.no_skip,
                      max_memory=args.max_memory, quick=width * height <= QUICK_PIXELS)
        _print_warnings(shader.warnings, args.file)
        if args.tiles:
            import numpy as np

            from .offline.tiles import bands

            rgba = np.concatenate([shader.render(width, height, **camera, rows=band).rgba
                                   for band in bands(height, args.tiles)])
            _report_not_finite(rgba, args.output)
            Frame(rgba).save(args.output)
            return 0
        frame = shader.render_in_pieces(width, height, **camera)  # Ctrl-C within ~0.25 s
        _report_not_finite(frame.rgba, args.output)
        frame.save(args.output)
        return 0

    return _reporting_errors("render", run)


def gallery_command(args: argparse.Namespace) -> int:
    def run() -> int:
        from .offline.gallery import make_gallery

        shaders = Path(args.shaders)
        if not shaders.is_dir():
            print(f"shadie gallery: error: {shaders} is not a folder of shaders", file=sys.stderr)
            return 1
        page = make_gallery(Path(args.output), shaders,
                            Path(args.data) if args.data else None, args.size,
                            movie=not args.no_movie, movie_size=args.movie_size,
                            movie_seconds=args.movie_seconds, arch=args.arch)
        print(page)
        return 0

    return _reporting_errors("gallery", run)


def _report_not_finite(rgba, output: str) -> None:
    """A warning when the shader returned NaN or infinity for some pixels."""
    from .frames import not_finite

    count = int(not_finite(rgba).sum())
    if count:
        kept = "kept as NaN or infinity in the EXR" if str(output).lower().endswith(".exr") \
            else "shown magenta"
        print(f"shadie render: warning: {count} of {rgba.shape[0] * rgba.shape[1]} pixels are "
              f"not finite (the shader returned NaN or infinity there; {kept})",
              file=sys.stderr)


def movie_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    params = _params(args, parser)

    def run() -> int:
        from .camera import DEFAULT_DISTANCE, DEFAULT_FOV
        from .offline.camera_path import CameraPath, read_path
        from .offline.movie import MovieSpec, make_movie

        camera = CameraPath(args.yaw, args.pitch,
                            args.distance if args.distance is not None else DEFAULT_DISTANCE,
                            args.fov if args.fov is not None else DEFAULT_FOV, args.orbit)
        if args.path:
            camera = read_path(args.path, camera)
        width, height = args.size
        spec = MovieSpec(Path(args.file), Path(args.output), args.start, args.duration,
                         args.fps, width, height, camera, params, dict(args.data), args.arch,
                         args.exr, not args.no_skip, args.max_memory)
        result = make_movie(spec, resume=args.resume, workers=args.workers,
                            scheduler=args.scheduler, progress=sys.stderr.isatty())
        print(f"rendered {result.rendered} frames ({result.reused} were there already)",
              file=sys.stderr)
        if result.failed:
            for i, error in sorted(result.failed.items()):
                print(f"shadie movie: frame {i} failed after retries: {error}", file=sys.stderr)
            print(f"shadie movie: {len(result.failed)} frames failed; the others are in "
                  f"{spec.work}; run again with --resume to render the failed ones",
                  file=sys.stderr)
            return 1
        for path in result.outputs if spec.kind != "folder" else [spec.work]:
            print(path)
        return 0

    return _reporting_errors("movie", run)


def view_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    params = _params(args, parser)

    def run() -> int:
        from .ui import view

        try:
            return view(args.file, arch=args.arch, datasets=dict(args.data), sets=params,
                        time_=args.time, progressive=args.progressive, exr=args.exr,
                        size=args.size, max_memory=args.max_memory,
                        workers=not args.one_process)
        except KeyboardInterrupt:
            return 130

    return _reporting_errors("view", run)


def _print_warnings(warnings: list, path: str) -> None:
    if warnings:
        from .pipeline import read_source

        print(render_all(warnings, read_source(path)), file=sys.stderr)


def dvh_command(args: argparse.Namespace) -> int:
    def run() -> int:
        from .dose_volume import dvh
        from .dose_volume.result import DEFAULT_D, DEFAULT_V

        result = dvh(args.path, args.structures, args.roi, plan=args.plan,
                     prescription_gy=args.prescription, d=args.d or DEFAULT_D,
                     v=args.v or DEFAULT_V, step_mm=args.step, bin_width_gy=args.bin_width,
                     arch=args.arch)
        for warning in result.warnings:
            print(warning, file=sys.stderr)
        if args.plot:
            result.plot(args.plot)
        if args.json:
            json.dump(result.to_json(), sys.stdout)
            print()
        elif args.csv:
            sys.stdout.write(result.to_csv())
        else:
            print(result.text())
        return 0

    return _reporting_errors("dvh", run)


def info_command(paths: list[str]) -> int:
    from .volumes4d import DataError
    from .volumes4d.info import describe

    status = 0
    for path in paths:
        try:
            print(describe(path))
        except DataError as err:
            print(err, file=sys.stderr)
            status = 1
    return status


def compile_command(path: str, output: str | None) -> int:
    try:
        compiled = compile(path, stop_after="emit")
    except ShaderFileError as err:
        print(err, file=sys.stderr)
        return 1
    except CompileError as err:
        print(render_all(err.diagnostics, err.source), file=sys.stderr)
        return 1
    _print_warnings(compiled.warnings, path)
    source = compiled.generated
    assert source is not None
    if output is None:
        sys.stdout.write(source)
    else:
        from pathlib import Path

        from .to_taichi.loader import write_atomic

        write_atomic(Path(output), source)
    return 0


def check_command(files: list[str], *, as_json: bool = False, summary: bool = False) -> int:
    status = 0
    reports = []
    for path in files:
        report: dict = {"file": path, "ok": False, "result": None, "datasets": [], "params": [],
                        "diagnostics": []}
        reports.append(report)
        try:
            # --json reports the module table too (what the kernels will take): the code
            # generator runs, still without Taichi
            compiled = compile(path, stop_after="emit" if as_json else "infer")
        except ShaderFileError as err:
            print(err, file=sys.stderr)
            report["diagnostics"].append({"code": "file", "severity": "error",
                                          "message": str(err)})
            status = 1
            continue
        except CompileError as err:
            print(render_all(err.diagnostics, err.source), file=sys.stderr)
            report["diagnostics"] = [d.to_json() for d in err.diagnostics]
            status = 1
            continue
        if compiled.diagnostics:
            print(render_all(compiled.diagnostics, compiled.source), file=sys.stderr)
        assert compiled.module is not None and compiled.typed is not None
        report.update(ok=True, result=str(compiled.typed.result),
                      diagnostics=[d.to_json() for d in compiled.diagnostics],
                      **declarations_json(compiled.module))
        if compiled.table is not None:
            report["module"] = compiled.table.to_dict()
        if summary:
            print(summary_text(path, compiled.module, str(compiled.typed.result)))
    if as_json:
        json.dump({"version": 1, "files": reports}, sys.stdout, indent=2)
        print()
    return status


def declarations_json(module: Module) -> dict:
    return {
        "datasets": [{"name": d.name, "kind": d.kind, "path": d.path,
                      "options": d.option_dict, "line": d.span.line} for d in module.datasets],
        "params": [{"name": p.name, "kind": p.kind, "type": str(p.type),
                    "default": list(p.default) if isinstance(p.default, tuple) else p.default,
                    "min": p.min, "max": p.max, "key": p.key, "line": p.span.line}
                   for p in module.params],
    }


def summary_text(path: str, module: Module, result: str) -> str:
    lines = [f"{path}: ok, returns {result}"]
    for d in module.datasets:
        options = "".join(f", {k}={v!r}" for k, v in d.options)
        if d.kind == "tf_param":  # as declared: source, lo, hi, key
            options = "".join(f", {v!r}" if k == "key" else f", {v:g}" for k, v in d.options)
        lines.append(f"  dataset    {d.name} = {d.kind}({d.path!r}{options})")
    for p in module.params:
        default = p.default if not isinstance(p.default, tuple) else \
            ", ".join(repr(c) for c in p.default)
        rng = f" in [{p.min!r}, {p.max!r}]" if p.min is not None else ""
        key = f" key '{p.key}'" if p.key else ""
        lines.append(f"  parameter  {p.name} = {default}{rng}{key}  ({p.kind})")
    if module.functions:
        lines.append("  functions  " + ", ".join(f"{f.name}({', '.join(f.params)})"
                                                   for f in module.functions))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
