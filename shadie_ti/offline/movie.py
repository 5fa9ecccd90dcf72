"""A movie: the frames of a shader over time and a camera path, and nothing lost.

Frame i of a movie shows T = start + i / fps, with the camera of `camera_path`, for
round(duration * fps) frames. The output is chosen by its suffix: `.mp4` (H.264
through imageio-ffmpeg), `.gif`, or no suffix: a folder of numbered PNG frames (EXR
with `exr=True`).

Nothing is lost:
1. Options and inputs are checked before any frame is rendered (the shader compiles,
   its parameters take the values, the data can be read, an MP4 has an even size).
2. Each finished frame is written atomically (a temporary name, then a rename) into
   the work folder: `OUT.parts/` beside a video, the output folder itself for frames.
   The folder's `settings.json` says which movie they belong to: the shader's text,
   its data files' sizes and times, and every option that changes a picture.
3. An interrupted run (Ctrl-C, SIGTERM, a killed process or worker) keeps every
   finished frame (a frame renders in pieces of about a quarter of a second, so a
   signal takes effect within about that); `resume=True` renders only the missing
   ones, and refuses when the settings differ. Without `resume`, a work folder that
   is already there is refused.
4. The video is assembled from the frames, written atomically, last; then the work
   folder of a video is removed.

Frames render in this process (the default, no Dask) or on a Dask cluster
(cluster.py), where only this process writes files.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import signal
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import OutputError
from ..version import __version__
from .spec import VIDEOS, MovieSpec, data_paths, render_frame

SETTINGS = "settings.json"


class MovieError(OutputError):
    """A movie that cannot be made as asked: one line saying why (exit status 1 or 2)."""

    @property
    def status(self) -> int:
        return self.exit_status


class Interrupted(Exception):
    """The run was stopped (Ctrl-C, SIGTERM); the finished frames are kept."""

    def __init__(self, done: int, total: int, work: Path, signum: int):
        super().__init__(f"interrupted: {done} of {total} frames are in {work}; run again "
                         "with --resume to finish")
        self.signum = signum


@dataclass
class Result:
    """What a run did: the files it produced, how many frames it rendered now and how
    many were there already, and the frames that failed (index -> error)."""

    outputs: list[Path]
    rendered: int
    reused: int
    failed: dict[int, str] = field(default_factory=dict)


def check(spec: MovieSpec) -> None:
    """The options, before anything is read or rendered."""
    if not spec.fps > 0 or not np.isfinite(spec.fps):
        raise MovieError(f"--fps must be positive, not {spec.fps}", 2)
    if not spec.duration > 0 or not np.isfinite(spec.duration):
        raise MovieError(f"--duration must be positive, not "
                         f"{spec.duration}", 2)
    if spec.output.suffix and spec.output.suffix.lower() not in VIDEOS:
        raise MovieError(f"{spec.output}: write .mp4, .gif, or a folder "
                         "of frames (a name without a suffix)", 2)
    if spec.exr and spec.kind != "folder":
        raise MovieError("--exr writes a folder of EXR frames; a video "
                         "is made from 8-bit frames (give a folder name instead)", 2)
    if spec.kind == "mp4" and (spec.width % 2 or spec.height % 2):
        raise MovieError(f"an MP4 (H.264) needs an even width and height, "
                         f"not {spec.width}x{spec.height}", 2)


def settings(spec: MovieSpec, paths: dict[str, Path] | None = None) -> dict:
    """What makes the frames what they are (the work folder's settings.json). `paths`:
    the data files the shader read (`Shader.data_paths`), else found from `spec`."""
    from ..volumes4d.files import signature

    text = spec.shader.read_bytes()
    paths = data_paths(spec) if paths is None else paths
    data = {name: [str(path), repr(signature(path))] for name, path in paths.items()}
    fields = asdict(spec)
    fields.update(shader=str(spec.shader.resolve()), output=None, camera=spec.camera.describe(),
                  params={k: list(v) if isinstance(v, (tuple, list)) else v
                          for k, v in sorted(spec.params.items())},
                  datasets={k: str(v) for k, v in sorted(spec.datasets.items())}, skip=None)
    return {"shadie-ti": __version__, "shader_sha256": hashlib.sha256(text).hexdigest(),
            "data": data, "movie": fields}


def prepare(spec: MovieSpec, resume: bool, paths: dict[str, Path] | None = None) -> list[int]:
    """Make or check the work folder; the frames still to render."""
    work, wanted = spec.work, settings(spec, paths)
    recorded = work / SETTINGS
    if recorded.exists():
        if not resume:
            done = len(list(work.glob(f"frame_*{spec.frame_suffix}")))
            raise MovieError(f"{work} holds {done} frames of an earlier "
                             "run; --resume to finish it, or remove the folder")
        try:
            before = json.loads(recorded.read_text())
        except (OSError, json.JSONDecodeError):
            before = None
        if before != wanted:
            changed = sorted(k for k in wanted if before is None or before.get(k) != wanted[k])
            raise MovieError(f"{work} holds frames made with other settings "
                             f"({', '.join(changed) or 'unreadable settings'}): resuming would "
                             "mix them; remove the folder, or resume with the same settings")
    elif work.exists() and any(work.iterdir()):
        raise MovieError(f"{work} exists and is not a movie's work folder; "
                         "choose another output")
    else:
        from ..frames import write_bytes

        write_bytes(recorded, json.dumps(wanted, indent=1, sort_keys=True).encode())
    for stale in work.glob(".frame_*"):  # a write that a killed run left unfinished
        stale.unlink(missing_ok=True)
    return [i for i in range(spec.count) if not spec.frame_path(i).exists()]


class _Stop:
    """SIGINT and SIGTERM set a flag that the frame loop reads between frames."""

    def __init__(self):
        self.signum = 0
        self._old = {}

    def __enter__(self):
        import threading

        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._old[signum] = signal.signal(signum, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.signum = signum

    def __exit__(self, *exc):
        for signum, handler in self._old.items():
            signal.signal(signum, handler)


def check_params(path: Path, params: dict) -> None:
    """The parameter values against the shader's declarations, without loading any data
    (a cluster run loads the data on the workers only); ValueError as `Shader.render`."""
    from ..params import Param, checked_value
    from ..pipeline import compile

    if path.name.endswith(".ti.py") or not params:
        return  # a compiled module's values are checked by the workers that load it
    module = compile(path).module
    declared = {p.name: p for p in module.params}
    transfers = {d.name: d for d in module.datasets if d.kind == "tf_param"}
    for name, value in params.items():
        if name in transfers:  # a transfer function's points: read as the workers will
            from ..binding import declared_transfer

            declared_transfer(transfers[name].option_dict, value, None)
            continue
        if name not in declared:
            raise ValueError(f"{path.name} has no parameter '{name}' (its parameters: "
                             f"{', '.join(declared) or 'none'})")
        d = declared[name]
        checked_value(Param(name, d.kind, str(d.type), d.default, d.min, d.max, d.key, "", 0),
                       value)


def make_movie(spec: MovieSpec, *, resume: bool = False, shader=None, workers: int | None = None,
               scheduler: str | None = None, progress: bool = True) -> Result:
    """Render the missing frames of `spec`, then assemble its output (module docstring)."""
    from contextlib import ExitStack

    from ..frames import save_image, write_bytes

    check(spec)
    with ExitStack() as stack:
        cluster = job = None
        if shader is None and (workers or scheduler):
            from .cluster import Cluster

            check_params(spec.shader, spec.params)
            cluster = stack.enter_context(Cluster(workers=workers, scheduler=scheduler))
            job = cluster.start(spec)  # every worker loads the job: errors before any frame
        else:
            if shader is None:
                from ..runtime import load

                shader = load(spec.shader, arch=spec.arch, datasets=spec.datasets,
                              skip=spec.skip, max_memory=spec.max_memory)
            shader.param_values(spec.params)  # a value the shader cannot take: now
        missing = prepare(spec, resume, shader.data_paths if shader is not None else None)
        total, reused = spec.count, spec.count - len(missing)
        bar = _progress(total, reused, progress)
        rendered, failed = 0, {}
        with _Stop() as stop:
            if cluster is None:
                from ..pieces import Stopped

                for i in missing:
                    if stop.signum:
                        break
                    try:
                        rgba = render_frame(shader, spec, i, stop=lambda: stop.signum)
                    except Stopped:
                        break  # this frame is not finished: nothing of it is written
                    save_image(rgba, spec.frame_path(i))
                    rendered += 1
                    bar.update(1)
            else:
                for i, data, error in cluster.frames(spec, job, missing, stop):
                    if error is not None:
                        failed[i] = error
                        continue
                    write_bytes(spec.frame_path(i), data)
                    rendered += 1
                    bar.update(1)
            bar.close()
            if stop.signum:
                raise Interrupted(reused + rendered, total, spec.work, stop.signum)
    if failed:
        return Result([], rendered, reused, failed)
    return Result(assemble(spec), rendered, reused)


def _progress(total: int, done: int, show: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="frame", disable=not show, file=sys.stderr,
                dynamic_ncols=True, smoothing=0.3)


def assemble(spec: MovieSpec) -> list[Path]:
    """The video from the frames, written atomically, and the work folder removed; for a
    folder of frames, the frames themselves."""
    frames = [spec.frame_path(i) for i in range(spec.count)]
    if spec.kind == "folder":
        return frames
    import imageio.v2 as imageio

    from ..atomic import write_with

    def encode(tmp: str) -> None:
        if spec.kind == "mp4":
            writer = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=spec.fps,
                                        codec="libx264", macro_block_size=1, quality=None,
                                        pixelformat="yuv420p",
                                        output_params=["-crf", "16", "-preset", "medium"])
            with writer:
                for path in frames:
                    writer.append_data(imageio.imread(path)[..., :3])
        else:
            import imageio.v3 as iio

            iio.imwrite(tmp, np.stack([imageio.imread(p)[..., :3] for p in frames]),
                        extension=".gif", duration=1000.0 / spec.fps, loop=0)

    write_with(spec.output, encode, spec.output.suffix)
    shutil.rmtree(spec.work)
    return [spec.output]


def shader_movie(shader, output: str | Path | None = None, *, start: float = 0.0,
                 duration: float = 4.0, fps: float = 10.0, width: int = 512,
                 height: int = 512, yaw: float = 0.0, pitch: float = 0.0,
                 distance: float | None = None, fov: float = 40.0, orbit: float = 0.0,
                 path: str | Path | None = None, params: dict | None = None,
                 exr: bool = False, resume: bool = False, progress: bool = False):
    """`Shader.movie`: frame i at T = start + i / fps for round(duration * fps) frames,
    the camera turning `orbit` degrees about the vertical over the movie (or following
    the keyframes of the JSON file `path`, docs/movies.md).

    With `output` (`.mp4`, `.gif`, or a folder for numbered PNG frames, EXR with
    `exr=True`), the frames are written atomically into a work folder, the video
    assembled last, and the files written are returned; `resume=True` finishes an
    interrupted run. Without `output`, the frames are returned as float32 RGBA arrays.
    """
    from .camera_path import CameraPath, read_path

    camera = CameraPath(yaw, pitch, distance, fov, orbit)
    if path is not None:
        camera = read_path(path, camera)
    spec = MovieSpec(shader.path, Path(output) if output is not None else Path("frames"),
                     start, duration, fps, width, height, camera, dict(params or {}),
                     {k: str(v) for k, v in shader.binding.overrides.items()}, shader.arch,
                     exr)
    if output is None:
        check(spec)
        shader.param_values(spec.params)
        return [render_frame(shader, spec, i) for i in range(spec.count)]
    result = make_movie(spec, resume=resume, shader=shader, progress=progress)
    if result.failed:
        raise MovieError(f"frames {sorted(result.failed)} failed")
    return result.outputs
