"""Transfer functions as parameters: piecewise-linear RGBA over a value range, from control
points (docs/language.md, `tf_param`).

A `TransferFunction` is a value range [lo, hi] and control points (value, r, g, b, a),
sorted by value, components in [0, 1]. Between two points each component is linear in the
value; below the first point and above the last it keeps that point's colour. The kernels
read it as a table of `TABLE_SIZE` RGBA entries, entry i at value lo + (i + 0.5) / N *
(hi - lo) (the cell centres of a 1D table, as `linear_query_1d_rgba` reads any table),
uploaded again when the points change: a new transfer function is a new table, never a
new kernel.

Where it comes from (`transfer_function`): a preset's name (`PRESETS`), a JSON file of
points (`save_json` writes one), a 1xN RGBA PNG or `.npy` table (each entry a point at its
cell centre), a list of points, the JSON form as a dict, or a `TransferFunction`.

NumPy (imported when a table is made: the front end reads `PRESETS` without it), Pillow
for PNG; no Taichi.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

#: entries of the table the kernels read
TABLE_SIZE = 256
#: the JSON form's marker and version
JSON_KEY = "shadie_transfer_function"

Point = tuple[float, float, float, float, float]  # value, r, g, b, a


class TransferFunctionError(ValueError):
    """A transfer function that cannot be used: one line saying why."""


#: name -> (points, whether their values are fractions of the declared range). CT presets
#: are in HU (as 3D Slicer's are), so they mean the same over any declared range; the
#: dose and MR presets span the declared range.
PRESETS: dict[str, tuple[tuple[Point, ...], bool]] = {
    "ct_bone": ((
        (-1000.0, 0.0, 0.0, 0.0, 0.0), (150.0, 0.75, 0.45, 0.35, 0.0),
        (300.0, 0.85, 0.65, 0.50, 0.20), (700.0, 0.95, 0.90, 0.85, 0.60),
        (2000.0, 1.0, 1.0, 0.95, 0.80)), False),
    "ct_soft_tissue": ((
        (-1000.0, 0.0, 0.0, 0.0, 0.0), (-150.0, 0.55, 0.25, 0.20, 0.0),
        (20.0, 0.85, 0.45, 0.35, 0.10), (80.0, 0.95, 0.65, 0.55, 0.25),
        (300.0, 1.0, 0.95, 0.90, 0.45), (2000.0, 1.0, 1.0, 1.0, 0.60)), False),
    "ct_lung": ((  # inside the lungs: the parenchyma faint, vessels and airway walls
        (-1000.0, 0.0, 0.0, 0.0, 0.0), (-850.0, 0.30, 0.30, 0.35, 0.0),
        (-600.0, 0.85, 0.70, 0.65, 0.05), (-300.0, 0.95, 0.75, 0.70, 0.30),
        (0.0, 0.90, 0.50, 0.40, 0.60), (2000.0, 1.0, 1.0, 1.0, 0.80)), False),
    "ct_vessels": ((
        (-1000.0, 0.0, 0.0, 0.0, 0.0), (120.0, 0.80, 0.20, 0.15, 0.0),
        (220.0, 0.90, 0.30, 0.20, 0.40), (450.0, 1.0, 0.90, 0.80, 0.80),
        (2000.0, 1.0, 1.0, 1.0, 0.90)), False),
    "dose": ((
        (0.0, 0.0, 0.0, 1.0, 0.0), (0.25, 0.0, 1.0, 1.0, 0.10), (0.5, 0.0, 1.0, 0.0, 0.20),
        (0.75, 1.0, 1.0, 0.0, 0.40), (1.0, 1.0, 0.0, 0.0, 0.60)), True),
    "mr": ((
        (0.0, 0.0, 0.0, 0.0, 0.0), (0.2, 0.30, 0.30, 0.30, 0.0), (0.5, 0.70, 0.70, 0.70, 0.30),
        (1.0, 1.0, 1.0, 1.0, 0.70)), True),
}


@dataclass(frozen=True)
class TransferFunction:
    """Control points over a value range; `table()` is what the kernels read."""

    lo: float
    hi: float
    points: tuple[Point, ...]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise TransferFunctionError(f"a transfer function's range needs lo < hi, not "
                                        f"[{self.lo}, {self.hi}]")
        if not self.points:
            raise TransferFunctionError("a transfer function needs at least one point")
        for point in self.points:
            if len(point) != 5 or not all(math.isfinite(v) for v in point):
                raise TransferFunctionError(f"a point is (value, r, g, b, a), five finite "
                                            f"numbers, not {point!r}")
            if not all(0.0 <= c <= 1.0 for c in point[1:]):
                raise TransferFunctionError(f"colour and opacity lie in [0, 1]: {point!r}")
        if any(a[0] > b[0] for a, b in zip(self.points, self.points[1:])):
            raise TransferFunctionError("a transfer function's points must be in value order")

    def table(self, size: int = TABLE_SIZE) -> np.ndarray:
        """(size, 4) float32 RGBA: the points interpolated at the cell centres."""
        import numpy as np

        at = cell_centres(size, self.lo, self.hi)
        values = np.array([p[0] for p in self.points], np.float64)
        out = np.empty((size, 4), np.float64)
        for channel in range(4):
            out[:, channel] = np.interp(at, values, [p[1 + channel] for p in self.points])
        return out.astype(np.float32)

    def to_json(self) -> dict:
        return {JSON_KEY: 1, "range": [self.lo, self.hi],
                "points": [list(p) for p in self.points]}

    def with_points(self, points: Sequence[Sequence[float]]) -> TransferFunction:
        """The same range, these points (sorted by value; checked as any)."""
        ordered = sorted((tuple(float(v) for v in p) for p in points), key=lambda p: p[0])
        return TransferFunction(self.lo, self.hi, tuple(ordered))  # type: ignore[arg-type]

    def colour_at(self, value: float) -> tuple[float, float, float]:
        """The curve's colour at `value` (linear between points, held beyond them)."""
        points = self.points
        if value <= points[0][0]:
            return points[0][1:4]
        for a, b in zip(points, points[1:]):
            if value <= b[0]:
                f = 0.0 if b[0] == a[0] else (value - a[0]) / (b[0] - a[0])
                return (a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]),
                        a[3] + f * (b[3] - a[3]))
        return points[-1][1:4]

    def moved(self, i: int, value: float | None = None,
              rgb: Sequence[float] | None = None,
              opacity: float | None = None) -> TransferFunction:
        """Point i with another value (held between its neighbours' values, or the range's
        ends), colour or opacity: what an editor's drag or colour does."""
        p = self.points[i]
        low = self.points[i - 1][0] if i > 0 else self.lo
        high = self.points[i + 1][0] if i + 1 < len(self.points) else self.hi
        v = p[0] if value is None else min(max(float(value), low), high)
        r, g, b = p[1:4] if rgb is None else (float(c) for c in rgb)
        a = p[4] if opacity is None else float(opacity)
        return TransferFunction(self.lo, self.hi,
                                (*self.points[:i], (v, r, g, b, a), *self.points[i + 1:]))

    def added(self, point: Sequence[float]) -> tuple[TransferFunction, int]:
        """With `point` among the others (in value order), and where it went."""
        new = tuple(float(v) for v in point)
        tf = self.with_points([*self.points, new])
        return tf, tf.points.index(new)

    def without(self, i: int) -> TransferFunction:
        """Point i removed; the last point stays."""
        if len(self.points) == 1:
            return self
        return TransferFunction(self.lo, self.hi, self.points[:i] + self.points[i + 1:])

    def save_json(self, path: str | Path) -> Path:
        """Written atomically: what `--set NAME=FILE.json` and `tf_param('FILE.json', ...)`
        read back."""
        from .atomic import write_text

        text = json.dumps(self.to_json(), indent=1) + "\n"
        return write_text(Path(path), text)

    def save_png(self, path: str | Path) -> Path:
        """The table as a 1x256 RGBA PNG (8 bits: a picture of it, and what
        `data1d_rgba` reads)."""
        import numpy as np
        from PIL import Image

        from .atomic import write_with

        data = np.clip(np.round(self.table() * 255), 0, 255).astype(np.uint8)[None]
        return write_with(Path(path), lambda tmp: Image.fromarray(data, "RGBA").save(
            tmp, format="PNG"), ".png")


def cell_centres(n: int, lo: float, hi: float) -> np.ndarray:
    """The values at which the entries of an n-entry table over [lo, hi] lie: entry i at
    lo + (i + 0.5) / n * (hi - lo), as `linear_query_1d_rgba` reads a table."""
    import numpy as np

    return lo + (np.arange(n) + 0.5) / n * (hi - lo)


def preset(name: str, lo: float, hi: float) -> TransferFunction:
    """The preset `name` over [lo, hi] (its CT points in HU; dose and MR across the
    range)."""
    if name not in PRESETS:
        raise TransferFunctionError(f"no transfer-function preset {name!r} (presets: "
                                    f"{', '.join(PRESETS)})")
    points, relative = PRESETS[name]
    if relative:
        points = tuple((lo + p[0] * (hi - lo), *p[1:]) for p in points)
    return TransferFunction(float(lo), float(hi), points)


def from_table(table: np.ndarray, lo: float, hi: float) -> TransferFunction:
    """A table of RGBA entries (N, 4) as points at its cell centres over [lo, hi]."""
    import numpy as np

    table = np.asarray(table, np.float64).reshape(-1, 4)
    at = cell_centres(len(table), lo, hi)
    return TransferFunction(float(lo), float(hi), tuple(
        (float(v), *(float(min(max(c, 0.0), 1.0)) for c in row))  # type: ignore[misc]
        for v, row in zip(at, table)))


def from_json(data: object, lo: float, hi: float, where: str) -> TransferFunction:
    """The JSON form (or a bare list of points) over [lo, hi]: the declared range wins,
    so a file saved over another range keeps its points' values."""
    points = data.get("points") if isinstance(data, dict) else data
    if not isinstance(points, list) or not all(isinstance(p, (list, tuple)) for p in points):
        raise TransferFunctionError(f"{where}: a transfer function is {{\"points\": [[value, "
                                    f"r, g, b, a], ...]}} or a list of such points")
    try:
        return TransferFunction(float(lo), float(hi), ((float(lo), 0.0, 0.0, 0.0, 0.0),)
                                ).with_points(points)
    except (TypeError, ValueError) as err:
        raise TransferFunctionError(f"{where}: {err}") from None


def transfer_function(source: object, lo: float, hi: float,
                      folder: Path | None = None) -> TransferFunction:
    """A transfer function over [lo, hi] from any accepted source (module docstring);
    relative paths from `folder` (the shader's, for a declaration), else the current one."""
    if isinstance(source, TransferFunction):
        return TransferFunction(float(lo), float(hi), source.points)
    if isinstance(source, (list, tuple, dict)):
        return from_json(source, lo, hi, "transfer function")
    if not isinstance(source, (str, Path)):
        raise TransferFunctionError(f"a transfer function is a preset name, a .json or .png "
                                    f"file, or points, not {type(source).__name__}")
    if isinstance(source, str) and source in PRESETS:
        return preset(source, lo, hi)
    path = Path(source)
    if folder is not None and not path.is_absolute():
        path = folder / path
    import numpy as np

    suffix = path.suffix.lower()
    if suffix not in (".json", ".png", ".npy"):
        raise TransferFunctionError(f"{source!r} is no transfer-function preset ("
                                    f"{', '.join(PRESETS)}) and no .json, .png or .npy file")
    try:
        if suffix == ".json":
            return from_json(json.loads(path.read_text(encoding="utf-8")), lo, hi, str(path))
        if suffix == ".npy":
            return from_table(np.load(path, allow_pickle=False), lo, hi)
        from PIL import Image

        with Image.open(path) as image:
            table = np.asarray(image.convert("RGBA"), np.float64)[0] / 255.0
        return from_table(table, lo, hi)
    except OSError as err:
        raise TransferFunctionError(f"{path}: error: cannot read the transfer function: "
                                    f"{err.strerror or err}") from None
    except json.JSONDecodeError as err:
        raise TransferFunctionError(f"{path}: error: not JSON: {err}") from None
