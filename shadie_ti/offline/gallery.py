"""The gallery: every shipped shader's picture beside its source, as one HTML page.

`shadie gallery OUT` (and `make demo`) renders each shader of a folder (`shaders/` by
default) on the sample data into `OUT/images/NAME.png`, a 4D movie of the dose shader
into `OUT/images/dose4d_cut.gif`, and writes `OUT/index.html`: the paper's Table 1
examples first, in its order, then the others by name; each with a one-line caption
(the first sentence of the shader's opening comment), its source, and the `shadie
render` command that makes the same picture; last, the DVH of the sample planning export
(`shadie dvh`) where the data has it. The page is one file with relative
links: it opens from disk, with no server. Every file is written atomically.
"""

from __future__ import annotations

import html
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from ..version import __version__

#: the paper's Table 1, in its order: (shader file, the name the paper gives it)
TABLE1 = (("mip.py", "MIP"), ("position.py", "Position"), ("implicit_phong.py", "Implicit"),
          ("tf.py", "TF"), ("tf_phong.py", "Phong"), ("dose4d_cut.py", "Dose"),
          ("mip_tumour.py", "MIP + Vol"), ("lung_phases.py", "Lung"))
MOVIE = "dose4d_cut.py"
VIEW = {"yaw": 30.0, "pitch": 15.0, "time": 1.0}


@dataclass
class Entry:
    path: Path
    label: str        # the Table 1 name, or the file's stem
    table1: bool
    caption: str
    image: str        # relative to the page
    command: str


def shaders_in_order(folder: Path) -> list[tuple[Path, str, bool]]:
    """The shaders of `folder`: Table 1's first in the paper's order, then the rest."""
    found = {p.name: p for p in sorted(folder.glob("*.py")) if not p.name.endswith(".ti.py")}
    first = [(found.pop(name), label, True) for name, label in TABLE1 if name in found]
    return first + [(p, p.stem, False) for p in found.values()]


def caption(source: str) -> str:
    """The first sentence of the shader's opening comment block."""
    lines = []
    for line in source.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    text = " ".join(lines)
    match = re.match(r"(.+?[.:])(\s|$)", text)
    return (match.group(1) if match else text).rstrip(":.") + "." if text else ""


def datasets_in(data: Path | None):
    """With `data`, the shaders' `../data/NAME` datasets read from data/NAME: a function
    of each declaration (`load(datasets=...)`), so the front end runs once, in `load`."""
    if data is None:
        return None

    def where(entry) -> str | None:
        prefix = "../data/"
        return str(data / entry.path.removeprefix(prefix)) \
            if entry.path.startswith(prefix) else None

    return where


def make_gallery(out: Path, shaders: Path, data: Path | None = None, size: int = 384,
                 movie: bool = True, movie_size: int = 256, movie_seconds: float = 4.0,
                 fps: float = 8.0, arch: str = "cpu", log=None) -> Path:
    """Render the gallery (module docstring); the path of index.html."""
    from ..frames import write_bytes
    from ..runtime import load
    from .camera_path import CameraPath
    from .movie import MovieSpec, make_movie

    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    images = out / "images"
    entries = []
    movie_file = None
    for path, label, table1 in shaders_in_order(shaders):
        datasets = datasets_in(data)
        name = f"{path.stem}.png"
        command = (f"shadie render {path.name} -o {name} --size {size}x{size} "
                   f"--yaw {VIEW['yaw']:g} --pitch {VIEW['pitch']:g} --time {VIEW['time']:g}")
        log(command)
        shader = load(path, arch=arch, datasets=datasets)
        shader.render(size, size, yaw=VIEW["yaw"], pitch=VIEW["pitch"],
                      time=VIEW["time"]).save(images / name)
        if movie and path.name == MOVIE:
            movie_file = f"{path.stem}.gif"
            log(f"shadie movie {path.name} -o {movie_file} --size {movie_size}x{movie_size} "
                f"--duration {movie_seconds:g} --fps {fps:g} --pitch {VIEW['pitch']:g} "
                "--orbit 60")
            spec = MovieSpec(path, images / movie_file, 0.0, movie_seconds, fps, movie_size,
                             movie_size, CameraPath(yaw=0.0, pitch=VIEW["pitch"], orbit=60.0),
                             {}, {k: str(v) for k, v in shader.data_paths.items()}, arch)
            _remove_stale(spec.work)
            make_movie(spec, shader=shader, progress=False)
        shader.close()
        entries.append(Entry(path, label, table1, caption(path.read_text(encoding="utf-8")),
                             f"images/{name}", command))
    evaluation = plan_evaluation(out, data if data is not None else shaders.parent / "data",
                                 arch, log)
    page = out / "index.html"
    write_bytes(page, page_html(entries, movie_file, evaluation).encode("utf-8"))
    return page


#: the planning export of the sample data whose DVH the gallery shows
EXPORT = "thorax_export"


def plan_evaluation(out: Path, data: Path, arch: str, log) -> tuple[str, str, str] | None:
    """The sample export's DVH (`shadie_ti.dvh`): its plot in `OUT/images/dvh_EXPORT.png`,
    and (image, table, command) for the page; None where the data has no export."""
    from .. import dvh

    folder = data / EXPORT
    if not (folder / "RS.dcm").is_file():
        return None
    image = f"dvh_{EXPORT}.png"
    command = f"shadie dvh data/{EXPORT} --plot {image}"
    log(command)
    result = dvh(folder, arch=arch)
    result.plot(out / "images" / image)
    return f"images/{image}", result.text().split("\n", 1)[1], command


def _remove_stale(work: Path) -> None:
    """A gallery is remade from scratch: an earlier run's movie frames go."""
    import shutil

    if work.exists():
        shutil.rmtree(work)


STYLE = """
body { background: #15171a; color: #d8dadf; font: 15px/1.45 system-ui, sans-serif;
       margin: 0 auto; max-width: 1180px; padding: 24px; }
h1 { font-weight: 600; margin: 0 0 4px; } h2 { font-weight: 500; margin: 36px 0 8px; }
p.lead { color: #a9adb6; margin: 0 0 16px; max-width: 820px; }
.card { display: flex; gap: 20px; background: #1d2024; border-radius: 8px;
        padding: 16px; margin: 16px 0; align-items: flex-start; }
.card img { width: 384px; max-width: 45vw; height: auto; border-radius: 4px;
            background: #000; flex: none; image-rendering: auto; }
.card img.wide { width: 560px; background: #fff; }
.text { min-width: 0; flex: 1; }
.text h3 { margin: 0 0 2px; font-weight: 600; } .tag { color: #7fb0ff; font-size: 13px; }
.caption { color: #c3c6cc; margin: 4px 0 10px; }
pre { background: #111316; border-radius: 4px; padding: 10px; overflow: auto;
      font: 12.5px/1.4 ui-monospace, monospace; max-height: 360px; margin: 0; }
code.cmd { display: block; color: #9fd39f; font: 12px ui-monospace, monospace;
           margin-top: 8px; word-break: break-all; }
footer { color: #80848c; font-size: 13px; margin-top: 40px; }
"""


def page_html(entries: list[Entry], movie_file: str | None,
              evaluation: tuple[str, str, str] | None = None) -> str:
    def card(e: Entry, image: str, note: str = "") -> str:
        source = html.escape(e.path.read_text(encoding="utf-8"))
        tag = "Table 1 of the paper" if e.table1 else "radiation oncology"
        return (f'<div class="card"><img src="{html.escape(image)}" alt="{html.escape(e.label)}">'
                f'<div class="text"><h3>{html.escape(e.label)} '
                f'<span class="tag">{e.path.name} &middot; {tag}</span></h3>'
                f'<div class="caption">{html.escape(e.caption)}{note}</div>'
                f"<pre>{source}</pre>"
                f'<code class="cmd">cd shaders; {html.escape(e.command)}</code></div></div>')

    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             "<title>Shadie-Ti gallery</title>", f"<style>{STYLE}</style></head><body>",
             "<h1>Shadie-Ti gallery</h1>",
             '<p class="lead">Each picture is one shader of 10 to 30 lines of Python-syntax '
             "code: what happens along one ray. Shadie-Ti type-checks it, compiles it to "
             "Taichi kernels and renders it, here on the CPU, from the sample phantoms "
             "(<code>shadie sample-data</code>). Open a shader in the viewer with "
             "<code>shadie FILE</code> to turn it and drag its parameters.</p>"]
    if movie_file:
        dose = next((e for e in entries if e.path.name == MOVIE), None)
        if dose is not None:
            parts.append("<h2>4D: the breathing thorax and its dose</h2>")
            parts.append(card(dose, f"images/{movie_file}",
                              " A movie over one breathing cycle (<code>shadie movie</code>)."))
    parts.append("<h2>The paper's Table 1</h2>")
    parts += [card(e, e.image) for e in entries if e.table1]
    others = [e for e in entries if not e.table1]
    if others:
        parts.append("<h2>Radiation oncology</h2>")
        parts += [card(e, e.image) for e in others]
    if evaluation is not None:
        image, table, command = evaluation
        parts.append("<h2>Plan evaluation</h2>")
        parts.append(f'<div class="card"><img class="wide" src="{html.escape(image)}" '
                     f'alt="DVH of the sample export"><div class="text"><h3>DVH '
                     f'<span class="tag">{EXPORT} &middot; plan dose and dose per phase'
                     f'</span></h3><div class="caption">Each ROI of the sample export\'s '
                     "structure set under its planned dose, and the band of its dose per "
                     "breathing phase (the mean of the phases dashed, their range shaded): "
                     f"<code>shadie dvh</code>.</div><pre>{html.escape(table)}</pre>"
                     f'<code class="cmd">{html.escape(command)}</code></div></div>')
    parts.append(f"<footer>Made by <code>shadie gallery</code>, Shadie-Ti {__version__}."
                 "</footer></body></html>")
    return "\n".join(parts) + "\n"
