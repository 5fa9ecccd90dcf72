"""`shadie movie` and `render --tiles`: videos and frame folders read back, Dask runs
bit-identical to the serial one, interrupted runs resumed with only the missing frames
rendered, tiles stitched exactly.

The movie shader is a 4D MIP of the small sample thorax whose frame follows T, so
consecutive frames differ where the chest moves. Videos are compared with in-process
`Shader.render` frames (an MP4 and a GIF are lossy: closely; a PNG folder: exactly).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

import shadie_ti
from shadie_ti.cli import main
from shadie_ti.frames import to_8bit
from shadie_ti.offline.camera_path import CameraPath, PathError, read_path
from shadie_ti.offline.tiles import bands

SHADER = """\
ct = data4d('{ct}')
step = float_param(0.02, 0.0002, 0.1, 'S')
frame = T * 2.5
m = -1000.0
for t in linspace(0, 1, length(E - S) / step):
    m = max(m, linear_query_4d(ct, (1 - t) * S + t * E, frame))
return (m + 1000) / 1600
"""
FPS, DURATION, SIZE = 4.0, 2.0, (40, 32)  # 8 frames: T = 0, 0.25, ... 1.75
COUNT = 8
CAMERA = CameraPath(yaw=-20, pitch=10, orbit=60)
REPORT = re.compile(r"rendered (\d+) frames \((\d+) were there already\)")


def plain_mode() -> int:
    """The mode `open(path, "w")` gives a new file under this process's umask."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@pytest.fixture(scope="module")
def movie_shader(sample_data, tmp_path_factory):
    folder = tmp_path_factory.mktemp("movie")
    path = folder / "breathing.py"
    path.write_text(SHADER.format(ct=(sample_data / "thorax_4dct").as_posix()))
    return path


@pytest.fixture(scope="module")
def expected(movie_shader):
    """Frame i as `Shader.render` makes it in this process: T = i / FPS, the orbit."""
    shader = shadie_ti.load(movie_shader)
    frames = [shader.render(*SIZE, camera=CAMERA.at(i, COUNT, i / FPS), time=i / FPS).rgba
              for i in range(COUNT)]
    shader.close()
    return np.stack(frames)


def movie_args(shader: Path, out: Path, *extra: str) -> list[str]:
    return ["movie", str(shader), "-o", str(out), "--fps", str(FPS), "--duration",
            str(DURATION), "--size", f"{SIZE[0]}x{SIZE[1]}", "--yaw", "-20", "--pitch", "10",
            "--orbit", "60", *extra]


def run(args: list[str]) -> int:
    """The CLI's exit status, usage errors (argparse's SystemExit) included."""
    try:
        return main(args)
    except SystemExit as stop:
        return stop.code


def read_folder(folder: Path) -> np.ndarray:
    return np.stack([iio.imread(p) for p in sorted(folder.glob("frame_*.png"))])


def rgb8(rgba: np.ndarray) -> np.ndarray:
    """What a PNG frame holds: the colour, 8-bit (frames.save_image)."""
    return to_8bit(rgba[..., :3])


def cli(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "shadie_ti", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def test_the_frames_follow_t_and_the_orbit(expected):
    assert expected.shape == (COUNT, SIZE[1], SIZE[0], 4)
    for a, b in zip(expected, expected[1:]):
        assert np.abs(a - b).max() > 0.05  # the chest moves and the camera turns


def test_png_folder_equals_render_exactly(movie_shader, expected, tmp_path, capsys):
    out = tmp_path / "frames"
    assert main(movie_args(movie_shader, out)) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out)
    assert REPORT.search(captured.err).groups() == (str(COUNT), "0")
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"frame_{i:06d}.png" for i in range(COUNT)] + ["settings.json"]
    np.testing.assert_array_equal(read_folder(out), rgb8(expected))
    # the mode a plain open() gives (0644 by default), not mkstemp's 0600 (atomic.py)
    assert {(p.stat().st_mode & 0o777) for p in out.iterdir()} == {plain_mode()}


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_videos_read_back(movie_shader, expected, tmp_path, suffix, capsys):
    out = tmp_path / f"breathing{suffix}"
    assert main(movie_args(movie_shader, out)) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # work folder removed
    assert out.stat().st_mode & 0o777 == plain_mode()
    video = iio.imread(out, index=None)[..., :3].astype(float)
    assert video.shape == (COUNT, SIZE[1], SIZE[0], 3)
    want = rgb8(expected).astype(float)
    error = np.abs(video - want).mean(axis=(1, 2, 3))
    assert error.max() < (3.0 if suffix == ".mp4" else 6.0), error
    # each frame is closest to its own render, not to its neighbours
    for i in range(COUNT):
        distances = np.abs(video[i] - want).mean(axis=(1, 2, 3))
        assert distances.argmin() == i
    if suffix == ".gif":
        assert iio.immeta(out, index=0)["duration"] == pytest.approx(1000 / FPS, abs=10)


def test_python_api_returns_the_frames_and_writes_videos(movie_shader, expected, tmp_path):
    shader = shadie_ti.load(movie_shader)
    frames = shader.movie(duration=DURATION, fps=FPS, width=SIZE[0], height=SIZE[1], yaw=-20,
                          pitch=10, orbit=60)
    np.testing.assert_array_equal(np.stack(frames), expected)
    paths = shader.movie(tmp_path / "m", duration=DURATION, fps=FPS, width=SIZE[0],
                         height=SIZE[1], yaw=-20, pitch=10, orbit=60)
    assert [p.name for p in paths] == [f"frame_{i:06d}.png" for i in range(COUNT)]
    np.testing.assert_array_equal(read_folder(tmp_path / "m"), rgb8(expected))
    shader.close()


def test_bad_options_fail_before_any_frame(movie_shader, tmp_path, capsys):
    cases = [
        (["--size", "41x32"], 2, "even width and height"),
        (["--fps", "0"], 2, "--fps must be positive"),
        (["--set", "step=abc"], 2, "parameter 'step' takes a number, not 'abc'"),
        (["--set", "nope=1"], 2, "no parameter 'nope'"),
        (["--set", "nope=1", "--workers", "2"], 2, "no parameter 'nope'"),
        (["--set", "step=x", "--scheduler", "tcp://127.0.0.1:9"], 2, "takes a number, not 'x'"),
        (["--data", f"ct={tmp_path / 'none'}"], 1, "no such file"),
        (["--path", str(tmp_path / "none.json")], 1, "cannot read the camera path"),
    ]
    for extra, status, words in cases:
        out = tmp_path / "bad.mp4"
        args = movie_args(movie_shader, out)
        if extra[0] == "--size":
            args[args.index("--size") + 1] = extra[1]
            extra = []
        assert run(args + extra) == status, extra
        assert words in capsys.readouterr().err, extra
        assert list(tmp_path.iterdir()) == [], extra  # no work folder, no frame
    assert main(["movie", str(movie_shader), "-o", str(tmp_path / "x.avi")]) == 2
    assert "write .mp4, .gif, or a folder" in capsys.readouterr().err


def test_existing_work_folder_is_refused_and_other_settings_too(movie_shader, tmp_path, capsys):
    out = tmp_path / "frames"
    assert main(movie_args(movie_shader, out, "--duration", "0.5")) == 0
    capsys.readouterr()
    assert main(movie_args(movie_shader, out, "--duration", "0.5")) == 1
    assert "--resume to finish it" in capsys.readouterr().err
    assert main(movie_args(movie_shader, out, "--duration", "0.5", "--resume")) == 0
    assert REPORT.search(capsys.readouterr().err).groups() == ("0", "2")
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert main(movie_args(movie_shader, out, "--duration", "0.5", "--resume",
                           "--set", "step=0.01")) == 1
    assert "other settings (movie)" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
    folder = tmp_path / "taken"
    folder.mkdir()
    (folder / "mine.txt").write_text("x")
    assert main(movie_args(movie_shader, folder)) == 1
    assert "is not a movie's work folder" in capsys.readouterr().err


def test_an_edited_shader_is_not_resumed(movie_shader, tmp_path, capsys):
    shader = tmp_path / "s.py"
    shader.write_text(movie_shader.read_text())
    out = tmp_path / "m.gif"
    work = tmp_path / "m.gif.parts"
    work.mkdir()
    args = movie_args(shader, out, "--duration", "0.5")
    assert main(args + ["--exr"]) == 2  # a video is made of 8-bit frames
    capsys.readouterr()
    # a run that stopped after its settings were written
    from shadie_ti.offline.movie import MovieSpec, prepare

    spec = MovieSpec(shader, out, 0.0, 0.5, FPS, *SIZE, CAMERA)
    work.rmdir()
    prepare(spec, resume=False)
    shader.write_text(shader.read_text().replace("1600", "1500"))
    assert main(args + ["--resume"]) == 1
    assert "shader_sha256" in capsys.readouterr().err


def wait_for_frames(folder: Path, count: int, process: subprocess.Popen, limit: float = 120):
    end = time.monotonic() + limit
    while time.monotonic() < end:
        if folder.exists() and len(list(folder.glob("frame_*.png"))) >= count:
            return
        if process.poll() is not None:
            raise AssertionError(f"finished before it could be stopped: {process.communicate()}")
        time.sleep(0.02)
    raise AssertionError("no frames appeared")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGKILL])
def test_killed_run_resumes_with_only_the_missing_frames(movie_shader, tmp_path, signum):
    """Slow frames (a fine step, no skipping) so the run is stopped with most undone."""
    out = tmp_path / "slow.mp4"
    work = tmp_path / "slow.mp4.parts"
    slow = movie_args(movie_shader, out, "--set", "step=0.0004", "--no-skip", "--duration",
                      "6", "--size", "48x48")
    process = cli(*slow)
    wait_for_frames(work, 2, process)
    process.send_signal(signum)
    _, err = process.communicate(timeout=60)
    kept = sorted(work.glob("frame_*.png"))
    if signum == signal.SIGINT:
        assert process.returncode == 130
        assert "interrupted:" in err and "--resume" in err and "Traceback" not in err
    else:
        assert process.returncode == -signal.SIGKILL
    assert 2 <= len(kept) < 24 and not out.exists()
    for path in kept:  # every frame kept is whole
        assert iio.imread(path).shape == (48, 48, 3)
    process = cli(*slow, "--resume")
    _, err = process.communicate(timeout=300)
    assert process.returncode == 0, err
    assert REPORT.search(err).groups() == (str(24 - len(kept)), str(len(kept)))
    assert not work.exists()
    video = iio.imread(out, index=None)
    assert video.shape == (24, 48, 48, 3)
    # the resumed movie equals one made in one go (the frames are PNG-exact before encoding)
    shader = shadie_ti.load(movie_shader)
    camera = CameraPath(yaw=-20, pitch=10, orbit=60)
    for i in (0, len(kept), 23):
        want = rgb8(shader.render(48, 48, camera=camera.at(i, 24, i / FPS), time=i / FPS,
                                  params={"step": 0.0004}).rgba)
        assert np.abs(video[i].astype(float) - want).mean() < 3.0, i
    shader.close()


def test_workers_render_bit_identical_frames(movie_shader, expected, tmp_path, capsys):
    out = tmp_path / "parallel"
    assert main(movie_args(movie_shader, out, "--workers", "2")) == 0
    assert REPORT.search(capsys.readouterr().err).groups() == (str(COUNT), "0")
    np.testing.assert_array_equal(read_folder(out), rgb8(expected))


def test_workers_keep_the_memory_budget(movie_shader, expected, tmp_path, capsys):
    """--max-memory reaches every worker: there the 4D CT (10 frames of 80 KiB with
    padding) keeps two frames on the device, and the frames are the same; a budget the
    two frames do not fit in is refused by the workers before any frame."""
    out = tmp_path / "budget"
    assert main(movie_args(movie_shader, out, "--workers", "2", "--max-memory", "300K")) == 0
    np.testing.assert_array_equal(read_folder(out), rgb8(expected))
    capsys.readouterr()
    assert run(movie_args(movie_shader, tmp_path / "none", "--workers", "2",
                          "--max-memory", "100K")) != 0
    err = capsys.readouterr().err
    assert "cannot load the shader" in err and "(--max-memory)" in err, err
    assert not (tmp_path / "none").exists() or not list((tmp_path / "none").glob("frame_*"))


def test_scheduler_cluster_survives_a_killed_worker(movie_shader, expected, tmp_path):
    """A real `dask scheduler` and two `dask worker`s on 127.0.0.1; one worker is killed
    after the first frames arrive, and the movie still completes, identical."""
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    bin_dir = Path(sys.executable).parent
    address_file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen(
        [bin_dir / "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", address_file], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = []
    try:
        end = time.monotonic() + 60
        while not address_file.exists() and time.monotonic() < end:
            time.sleep(0.1)
        address = json.loads(address_file.read_text())["address"]
        for _ in range(2):
            workers.append(subprocess.Popen(
                [bin_dir / "dask", "worker", address, "--nthreads", "1", "--no-nanny",
                 "--no-dashboard", "--host", "127.0.0.1"], env=env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "cluster"
        count = 24
        process = cli(*movie_args(movie_shader, out, "--scheduler", address, "--duration",
                                  "6", "--set", "step=0.001", "--no-skip"))
        wait_for_frames(out, 3, process, limit=180)
        workers[0].kill()
        assert len(list(out.glob("frame_*.png"))) < count - 4  # most were still to come
        _, err = process.communicate(timeout=300)
        assert process.returncode == 0, err
        assert REPORT.search(err).groups() == (str(count), "0")
        shader = shadie_ti.load(movie_shader)
        want = [rgb8(shader.render(*SIZE, camera=CAMERA.at(i, count, i / FPS), time=i / FPS,
                                      params={"step": 0.001}).rgba) for i in range(count)]
        shader.close()
        np.testing.assert_array_equal(read_folder(out), np.stack(want))
    finally:
        for process in [*workers, scheduler]:
            process.kill()
            process.wait()


def test_scheduler_that_does_not_answer(movie_shader, tmp_path, capsys):
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert main(movie_args(movie_shader, tmp_path / "m", "--scheduler",
                               "tcp://127.0.0.1:9")) == 1
    assert "no Dask scheduler answers at tcp://127.0.0.1:9" in capsys.readouterr().err


def test_tiles_stitch_exactly(movie_shader, tmp_path):
    from shadie_ti.frames import read_exr

    whole, tiled = tmp_path / "whole.exr", tmp_path / "tiled.exr"
    camera = ["--size", "37x29", "--yaw", "30", "--pitch", "-15", "--time", "0.7"]
    assert main(["render", str(movie_shader), "-o", str(whole), *camera]) == 0
    assert main(["render", str(movie_shader), "-o", str(tiled), "--tiles", "5", *camera]) == 0
    np.testing.assert_array_equal(read_exr(tiled), read_exr(whole))
    assert bands(29, 5) == [(0, 6), (6, 12), (12, 17), (17, 23), (23, 29)]
    assert bands(3, 8) == [(0, 1), (1, 2), (2, 3)]


def test_tiles_on_workers_stitch_exactly(movie_shader, tmp_path):
    from shadie_ti.frames import read_exr

    whole, tiled = tmp_path / "whole.exr", tmp_path / "tiled.exr"
    camera = ["--size", "37x29", "--yaw", "30", "--time", "1.3"]
    assert main(["render", str(movie_shader), "-o", str(whole), *camera]) == 0
    assert main(["render", str(movie_shader), "-o", str(tiled), "--tiles", "4", "--workers",
                 "2", *camera]) == 0
    np.testing.assert_array_equal(read_exr(tiled), read_exr(whole))


def test_camera_keyframes(tmp_path):
    path = tmp_path / "path.json"
    path.write_text(json.dumps([{"time": 0, "yaw": 0}, {"time": 1, "yaw": 90, "pitch": 20},
                                {"time": 3, "yaw": 90, "distance": 4, "pan": [0.1, 0]}]))
    camera = read_path(path, CameraPath(pitch=5, distance=2.5))
    at = [camera.at(0, 1, t) for t in np.linspace(-1, 4, 501)]
    yaw = np.array([c.yaw for c in at])
    assert camera.at(0, 1, 0).pitch == 5 and camera.at(0, 1, 1).yaw == 90
    assert camera.at(0, 1, 3).distance == 4 and camera.at(0, 1, 3).pan == (0.1, 0.0)
    assert camera.at(0, 1, 9).yaw == 90 and camera.at(0, 1, -5).yaw == 0
    step = np.diff(yaw)
    assert np.abs(np.diff(step)).max() < 0.05  # smooth: no kink at the keyframes
    for bad, words in [("[]", "non-empty JSON list"), ('[{"yaw": 1}]', "\"time\""),
                       ('[{"time": 1}, {"time": 1}]', "times must increase"),
                       ('[{"time": 0, "zoom": 2}]', "unknown keys zoom"),
                       ('[{"time": 0, "fov": 200}]', "0 < fov < 180"), ("{", "not JSON"),
                       ('[{"time": 0}, {"time": 1, "distance": 2}]', "first does not")]:
        path.write_text(bad)
        with pytest.raises(PathError, match=re.escape(words)):
            read_path(path, CameraPath())


def test_orbit_loops_without_a_repeated_frame():
    camera = CameraPath(yaw=10, orbit=360)
    yaws = [camera.at(i, 12, 0.0).yaw for i in range(12)]
    assert yaws[0] == 10 and yaws[-1] == pytest.approx(10 + 330)
