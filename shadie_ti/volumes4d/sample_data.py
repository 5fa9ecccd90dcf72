"""`shadie sample-data DIR`: the demo datasets of docs/data.md, with fixed seeds, in the
formats users bring from the clinic.

    head_ct/            head-and-neck CT, DICOM series, HU
    thorax_ct/          the thorax at exhale (phase 0), DICOM series, HU
    thorax_4dct.mha     10-phase 4D thorax CT, MHA (int16 HU, frame interval 0.4 s)
    thorax_dose.dcm     the planned dose, DICOM RT Dose, Gy, on its own coarser grid
                        and origin around the tumour
    thorax_dose4d.mha   the dose of each phase on that grid, 4D MHA, Gy
    thorax_itv.nii.gz   ITV mask (1 inside the union of the tumour positions), NIfTI
    thorax_export/      the thorax as a planning system exports it, one folder: the 4D
                        CT as a series per phase ('CT 4D 0%' ... 'CT 4D 90%', with
                        NominalPercentageOfRespiratoryPhase), an RT Structure Set drawn
                        on the 0% phase (BODY, LUNGS, SPINAL_CORD, GTV, ITV), the planned
                        RT Dose ('planned dose'), an RT Dose per phase ('4D dose'), an
                        RT Plan
    tf/bone.png, tf/jet.png, tf/hot.png, tf/gray.png   1x256 RGBA tables

The CTs look like a scanner's images rather than label maps, in three steps:

1. Anatomy with partial-volume edges (`head_anatomy`, `thorax_anatomy`): the shapes,
   HU levels and painting order of `phantoms.head_ct` and `phantoms.thorax_ct`, each
   shape painted with the fraction of a voxel it covers, computed from a first-order
   signed distance to its surface in voxels, clip(0.5 - d, 0, 1). A surface between
   voxel centres then shows as the intermediate values a finite voxel integrates,
   not as one-voxel steps (the terraces Phong shading makes of a thresholded label).
2. The scanner's point-spread function: a Gaussian of `PSF_SIGMA` voxels.
3. Correlated noise: white Gaussian noise through the same Gaussian (a scanner's
   reconstruction kernel sets both its resolution and its noise's grain), scaled to
   `NOISE_HU` after filtering, inside the patient only: air stays -1000, so empty
   space stays empty. Seeded per dataset and per breathing phase: a 4D CT's phases
   have different noise, and the same seed writes the same bytes.

Dose, ITV and tables are the phantoms' own. Names match what the shipped shaders
declare (they leave out the suffix). Every file is written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import phantoms
from .phantoms import (
    AIR,
    BLOOD,
    BRAIN_GREY,
    BRAIN_WHITE,
    CANCELLOUS,
    CORTICAL,
    CSF,
    FAT,
    LIVER,
    LUNG,
    MUSCLE,
    TOOTH,
    TUMOUR_HU,
    TUMOUR_RADIUS,
)
from .writers import (
    RoiSpec,
    atomic,
    uid,
    write_dicom_series,
    write_mha,
    write_nifti,
    write_rt_dose,
    write_rt_plan,
    write_rt_struct,
)


@dataclass(frozen=True)
class Sizes:
    head: tuple[int, int, int]
    thorax: tuple[int, int, int]
    dose_spacing_mm: float


DEFAULT = Sizes(head=(256, 256, 256), thorax=(256, 192, 128), dose_spacing_mm=4.0)
SMALL = Sizes(head=(32, 32, 32), thorax=(32, 24, 16), dose_spacing_mm=16.0)
HEAD_EXTENT_MM = (240.0, 240.0, 240.0)
THORAX_EXTENT_MM = (400.0, 300.0, 260.0)
# the dose grid: a box around the tumour, not the CT's box
DOSE_CENTRE_MM = (-60.0, 5.0, 10.0)
DOSE_EXTENT_MM = (200.0, 160.0, 140.0)
PHASE_INTERVAL_S = 0.4  # ten phases of a 4 s breathing cycle

PSF_SIGMA = 0.8  # voxels: the scanner's point-spread function, also the noise's grain
NOISE_HU = 15.0  # standard deviation of the (filtered) noise in uniform tissue
PSF_TRUNCATE = 3.0  # the Gaussian's reach in sigmas: 5 taps, as good as 7 here and faster
# noise fades in over the first 100 HU above air, so air (outside and in the airways)
# stays exactly AIR, as `shadie info` shows it, and empty space stays empty for skipping
NOISE_RAMP_HU = 100.0
HEAD_SEED, THORAX_SEED = 1, 100  # per dataset; a thorax phase adds its index


def dose_grid(spacing: float) -> phantoms.Grid:
    shape = tuple(int(round(e / spacing)) for e in DOSE_EXTENT_MM)
    return phantoms.centred_grid(shape, DOSE_EXTENT_MM, DOSE_CENTRE_MM)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- partial volume


def _inside(f, gradient, level: float) -> np.ndarray:
    """The fraction of each voxel where f < level: (f - level) / gradient is the signed
    distance to that surface in voxels, to first order."""
    return np.clip(0.5 - (f - level) / gradient, 0.0, 1.0)


@dataclass(frozen=True)
class _Field:
    """A level-set function f over an index box of the canvas, and the length of its
    gradient per voxel step."""

    box: tuple[slice, ...]
    f: np.ndarray
    gradient: np.ndarray | np.float32

    def inside(self, level: float) -> np.ndarray:
        return _inside(self.f, self.gradient, level)

    def between(self, low: float, high: float) -> np.ndarray:
        """The fraction where low < f < high: exact for a slab thinner than a voxel too."""
        return self.inside(high) - self.inside(low)


_ALL = (slice(None),) * 3
_INF = np.inf


class _Canvas:
    """HU on a grid, painted shape by shape in the phantoms' order, each shape blended
    by the fraction of each voxel it covers. Shapes are evaluated only in their
    bounding box (plus a voxel), which keeps small ones cheap on a big grid."""

    def __init__(self, grid: phantoms.Grid, background: float):
        self.hu = np.full(grid.shape, background, np.float32)
        self.axes = grid.axes()
        self.spacing = tuple(np.float32(s) for s in grid.spacing)

    def box(self, low: Sequence[float] | np.ndarray, high: Sequence[float] | np.ndarray
            ) -> tuple[slice, ...]:
        """The voxels whose centres lie within a voxel of the box [low, high] (mm)."""
        return tuple(slice(int(np.searchsorted(c, lo - s)), int(np.searchsorted(c, hi + s)))
                     for c, s, lo, hi in zip(self.axes, self.spacing, low, high))

    def mesh(self, box: tuple[slice, ...] = _ALL) -> list[np.ndarray]:
        x, y, z = (c[b] for c, b in zip(self.axes, box))
        return [x[:, None, None], y[None, :, None], z[None, None, :]]

    def paint(self, value: float, box: tuple[slice, ...], coverage) -> None:
        view = self.hu[box]
        view += coverage * (np.float32(value) - view)

    def layers(self, field: _Field, levels_values: Sequence[tuple[float, float]],
               extra=1.0) -> None:
        """Nested shells of one field, outermost first: each level's value replaces the
        one outside it where it covers, so a voxel holding several thin layers (a skull
        at 7.5 mm) gets each in proportion. `extra` multiplies every coverage (a
        half-space, say)."""
        previous = None
        for level, value in levels_values:
            coverage = field.inside(level) * extra
            if previous is None:
                self.paint(value, field.box, coverage)
            else:
                self.hu[field.box] += coverage * np.float32(value - previous)
            previous = value

    def ellipsoid(self, centre: Sequence[float], radii: Sequence[float], reach: float = 1.0,
                  low: Sequence[float] = (-_INF,) * 3,
                  high: Sequence[float] = (_INF,) * 3) -> _Field:
        """f = sum(((x - c) / r)^2), below 1 inside; two radii make an elliptic cylinder
        along z. Its box holds f < reach, clipped to [low, high]."""
        extent = [r * reach ** 0.5 for r in radii] + [_INF] * (3 - len(radii))
        centres = list(centre) + [0.0] * (3 - len(centre))
        box = self.box([max(c - r, lo) for c, r, lo in zip(centres, extent, low)],
                       [min(c + r, hi) for c, r, hi in zip(centres, extent, high)])
        mesh = self.mesh(box)
        f = gradient = np.zeros((), np.float32)  # float32 zero, broadcast to the box
        for axis, (c, r) in enumerate(zip(centre, radii)):
            u = (mesh[axis] - np.float32(c)) / np.float32(r)
            f = f + u * u
            g = u * (self.spacing[axis] / np.float32(r))  # half of d(u^2) per voxel step
            gradient = gradient + g * g
        return _Field(box, f, np.maximum(2.0 * np.sqrt(gradient), 1e-6))

    def along(self, axis: int, box: tuple[slice, ...] = _ALL) -> _Field:
        """f = the coordinate along an axis (mm), over a box: half-spaces and slabs."""
        return _Field(box, self.mesh(box)[axis], self.spacing[axis])

    def tube(self, start, end, radius: float) -> tuple[tuple[slice, ...], np.ndarray]:
        """The box of the segment start-end and the fraction of each voxel there within
        `radius` (mm) of it."""
        p0 = np.asarray(start, np.float32)
        p1 = np.asarray(end, np.float32)
        box = self.box(np.minimum(p0, p1) - radius, np.maximum(p0, p1) + radius)
        x, y, z = self.mesh(box)
        d = p1 - p0
        t = np.clip(((x - p0[0]) * d[0] + (y - p0[1]) * d[1] + (z - p0[2]) * d[2])
                    / np.float32(d @ d), 0.0, 1.0)
        offsets = [x - p0[0] - t * d[0], y - p0[1] - t * d[1], z - p0[2] - t * d[2]]
        distance = np.sqrt(sum(o * o for o in offsets))
        # the distance's gradient is the unit offset; per voxel step, scaled by the spacing
        step = np.sqrt(sum((o * s) ** 2 for o, s in zip(offsets, self.spacing)))
        gradient = np.maximum(step / np.maximum(distance, 1e-6), 1e-6)
        return box, _inside(distance, gradient, radius)

    def discs(self, z: np.ndarray, period_mm: float, level: float) -> np.ndarray:
        """The fraction of each voxel where sin(z / period) > level (intervertebral discs)."""
        angle = z / np.float32(period_mm)
        gradient = np.abs(np.cos(angle)) * (self.spacing[2] / np.float32(period_mm))
        return _inside(-np.sin(angle), np.maximum(gradient, 1e-6), -level)


def head_anatomy(grid: phantoms.Grid) -> np.ndarray:
    """`phantoms.head_ct` without its noise, with partial-volume edges (HU, float32)."""
    canvas = _Canvas(grid, AIR)
    paint, ellipsoid, along = canvas.paint, canvas.ellipsoid, canvas.along
    centre: tuple[float, ...]  # (x, y) of a cylinder, (x, y, z) of an ellipsoid
    radii: tuple[float, ...]
    # neck: a soft-tissue cylinder below the skull base, with spine and trachea
    neck = ellipsoid((0, 10), (58, 62), high=(_INF, _INF, -30))
    canvas.layers(neck, [(1.0, 30.0), (0.95, FAT), (0.80, MUSCLE)],
                  extra=along(2, neck.box).inside(-30))
    vertebra = ellipsoid((0, 32), (13, 12), high=(_INF, _INF, 0))
    vertebra_z = along(2, vertebra.box)
    in_vertebra = vertebra.inside(1.0) * vertebra_z.inside(0)
    paint(CANCELLOUS, vertebra.box, in_vertebra)
    paint(80.0, vertebra.box, in_vertebra * canvas.discs(vertebra_z.f, 4.5, 0.85))
    for value, centre, radii, top in [(CSF, (0, 50), (6, 6), 0),  # spinal canal
                                      (AIR, (0, -28), (8, 7), -20)]:  # trachea
        shape = ellipsoid(centre, radii, high=(_INF, _INF, top))
        paint(value, shape.box, shape.inside(1.0) * along(2, shape.box).inside(top))
    # face: soft tissue in front of and below the cranium, with skin and fat layers
    canvas.layers(ellipsoid((0, -42, -8), (52, 54, 50)),
                  [(1.0, 30.0), (0.93, FAT), (0.85, MUSCLE)])
    shapes = [(30.0, (0, -96, 2), (11, 16, 22)),  # nose
              (AIR, (0, -84, 2), (6, 14, 15))]  # nostrils, nasal cavity
    shapes += [(30.0, (side * 74, 6, 22), (6, 13, 22)) for side in (-1, 1)]  # ears
    for value, centre, radii in shapes:
        shape = ellipsoid(centre, radii)
        paint(value, shape.box, shape.inside(1.0))
    # cranium: skin, fat, skull (cortical tables around a diploe), brain
    centre = (0.0, 4.0, 45.0)
    canvas.layers(ellipsoid(centre, (72.0, 90.0, 72.0)), [
        (1.0, 30.0), (0.95, FAT), (0.90, CORTICAL), (0.85, 650.0), (0.80, CORTICAL),
        (0.76, BRAIN_GREY)])
    white = ellipsoid(centre, (54, 70, 54))
    paint(BRAIN_WHITE, white.box, white.inside(1.0))
    # facial skeleton: a shell of bone under the face's soft tissue, above the jaw
    bone = ellipsoid((0, -40, -2), (44, 46, 38), low=(-_INF, -_INF, -30))
    paint(CORTICAL, bone.box, bone.between(0.78, 1.0) * (1 - along(2, bone.box).inside(-30)))
    shapes = []
    for side in (-1, 1):
        shapes += [(CSF, (side * 9, 8, 50), (5, 24, 10)),  # lateral ventricles
                   # orbits cut through the bone, the eyes inside them
                   (FAT, (side * 30, -70, 20), (17, 20, 15)),
                   (12.0, (side * 30, -76, 20), (12, 12, 12)),
                   (90.0, (side * 30, -87, 20), (4, 2, 4)),  # the lens
                   (AIR, (side * 24, -52, -8), (14, 16, 14))]  # maxillary sinus
    shapes += [(AIR, (0, -74, 58), (16, 7, 9)),  # frontal sinus
               (AIR, (0, -58, 5), (8, 20, 14))]  # nasal cavity
    for value, centre, radii in shapes:
        shape = ellipsoid(centre, radii)
        paint(value, shape.box, shape.inside(1.0))
    # mandible: a U of bone; teeth: an arc of small dense columns above it
    jaw = ellipsoid((0, -40), (38, 42), reach=1.05, low=(-_INF, -_INF, -55), high=(_INF, -25, -42))
    arc = jaw.between(0.75, 1.05) * along(1, jaw.box).inside(-25)
    paint(CORTICAL, jaw.box, arc * along(2, jaw.box).between(-55, -42))
    for angle in np.linspace(-1.2, 1.2, 14):
        tx, ty = 34 * np.sin(angle), -40 - 38 * np.cos(angle)
        tooth = ellipsoid((tx, ty), (3.5, 3.5), low=(-_INF, -_INF, -42), high=(_INF, _INF, -30))
        paint(TOOTH, tooth.box, tooth.inside(1.0) * along(2, tooth.box).between(-42, -30))
    return canvas.hu


def thorax_anatomy(grid: phantoms.Grid, phase: float) -> np.ndarray:
    """`phantoms.thorax_ct` without its noise, with partial-volume edges (HU, float32)."""
    canvas = _Canvas(grid, AIR)
    paint, ellipsoid, along = canvas.paint, canvas.ellipsoid, canvas.along
    s = phantoms.breathing(phase)
    expand = 1.0 + 0.04 * s  # the chest wall rises at inhale
    body = ellipsoid((0, 0), (165 * expand, 115 * expand))
    canvas.layers(body, [(1.0, 30.0), (0.97, FAT), (0.82, MUSCLE)])
    # diaphragm dome: moves down 18 mm at inhale; the liver fills what is below it
    x, y, z = canvas.mesh()
    r2 = (x * x + y * y) / np.float32(110.0 ** 2)
    dome = np.float32(-55.0 - 18.0 * s) + 35.0 * (1.0 - np.minimum(r2, 1.0))
    slope = np.where(r2 < 1.0, np.float32(70.0 / 110.0 ** 2), np.float32(0.0))  # -d dome/dx / x
    sx, sy, sz = canvas.spacing
    tilt = np.sqrt((slope * x * sx) ** 2 + (slope * y * sy) ** 2 + sz * sz)
    below = _inside(z - dome, tilt, 0.0)
    lungs = np.zeros(grid.shape, np.float32)
    for side in (-1, 1):
        lung = ellipsoid((side * 72 * expand, 5, 25), (58 * expand, 78 * expand, 120))
        np.maximum(lungs[lung.box], lung.inside(1.0), out=lungs[lung.box])
    lungs *= 1.0 - below
    paint(LUNG - 40.0 * s, _ALL, lungs)
    paint(LIVER, body.box, below[body.box] * body.inside(0.8))
    for start, end, radius in phantoms._vessels(seed=7):
        box, vessel = canvas.tube(start, end, radius)
        paint(BLOOD, box, vessel * lungs[box])
    # mediastinum: heart, aorta
    for value, radii in [(MUSCLE, (52, 45, 55)), (BLOOD, (38, 32, 40))]:
        heart = ellipsoid((15, -25, -10 - 6 * s), radii)
        paint(value, heart.box, heart.inside(1.0))
    aorta = ellipsoid((8, 35), (13, 13), low=(-_INF, -_INF, -80), high=(_INF, _INF, 90))
    paint(BLOOD, aorta.box, aorta.inside(1.0) * along(2, aorta.box).between(-80, 90))
    # spine (cortical ring around cancellous bone), spinal canal, sternum, ribs
    spine = ellipsoid((0, 78), (20, 18))
    canvas.layers(spine, [(1.0, CORTICAL), (0.7, CANCELLOUS)])
    paint(80.0, spine.box, spine.inside(0.7) * canvas.discs(along(2, spine.box).f, 6.0, 0.9))
    canal = ellipsoid((0, 102), (8, 8))
    paint(CSF, canal.box, canal.inside(1.0))
    front = -105 * expand
    box = canvas.box((-14, front - 6, -90), (14, front + 6, 90))
    paint(700.0, box, along(0, box).between(-14, 14) * along(1, box).between(front - 6, front + 6)
          * along(2, box).between(-90, 90))
    ring = ellipsoid((0, 0), (150 * expand, 102 * expand), reach=1.06, low=(-_INF, -95, -_INF))
    arch = ring.between(0.94, 1.06) * (1.0 - along(1, ring.box).inside(-95))
    band_gradient = np.sqrt((0.15 * sy) ** 2 + sz * sz)
    y_low, y_high = -95.0, 102 * expand * 1.06 ** 0.5
    for level in np.arange(-120.0, 140.0, 24.0):
        rib_z = level + 4.0 * s
        box = canvas.box((-_INF, -_INF, rib_z + 0.15 * y_low - 5), (_INF, _INF,
                                                                 rib_z + 0.15 * y_high + 5))
        box = ring.box[:2] + box[2:]
        _, y, z = canvas.mesh(box)
        band = _Field(box, z - np.float32(rib_z) - np.float32(0.15) * y, band_gradient)
        paint(CORTICAL, box, arch * band.between(-5.0, 5.0))
    # the tumour: soft tissue in the right lower lobe
    tumour = ellipsoid(phantoms.tumour_centre(phase), (TUMOUR_RADIUS,) * 3)
    paint(TUMOUR_HU, tumour.box, tumour.inside(1.0))
    return canvas.hu


# ---------------------------------------------------------------------- the scanner


def _psf_noise_gain() -> float:
    """The standard deviation of unit white noise after the PSF (scipy's discrete kernel:
    radius int(truncate * sigma + 0.5), normalised), per axis cubed."""
    radius = int(PSF_TRUNCATE * PSF_SIGMA + 0.5)
    taps = np.exp(-0.5 * (np.arange(-radius, radius + 1) / PSF_SIGMA) ** 2)
    taps /= taps.sum()
    return float(np.sum(taps ** 2) ** 1.5)


def scan(anatomy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """What a scanner makes of `anatomy` (HU): blurred by its PSF, with its correlated
    noise in the patient. One filter does both, as both are linear: the white noise is
    added before the PSF, scaled so that it has NOISE_HU after it."""
    from scipy.ndimage import gaussian_filter

    noisy = rng.standard_normal(anatomy.shape, dtype=np.float32)
    noisy *= np.clip((anatomy - AIR) * np.float32(1.0 / NOISE_RAMP_HU), 0.0, 1.0)
    noisy *= np.float32(NOISE_HU / _psf_noise_gain())
    noisy += anatomy
    hu = gaussian_filter(noisy, PSF_SIGMA, truncate=PSF_TRUNCATE)
    # the PSF never goes below the darkest input; noise near air could, by a hair
    return np.maximum(hu, np.float32(AIR), out=hu)


def head_ct(grid: phantoms.Grid, seed: int = 0) -> np.ndarray:
    """The sample head-and-neck CT (HU, float32) on `grid`."""
    return scan(head_anatomy(grid), np.random.default_rng([seed, HEAD_SEED]))


def thorax_ct(grid: phantoms.Grid, phase: int, seed: int = 0) -> np.ndarray:
    """One phase of the sample 4D thorax CT (HU, float32): its own noise per phase."""
    return scan(thorax_anatomy(grid, phase), np.random.default_rng([seed, THORAX_SEED + phase]))


# ---------------------------------------------------------------------- files


def _save_png(path: Path, rgba: np.ndarray) -> None:
    from PIL import Image

    pixels = (np.clip(rgba, 0, 1) * 255 + 0.5).astype(np.uint8)[None, :, :]
    atomic(path, lambda tmp: Image.fromarray(pixels, mode="RGBA").save(tmp, format="PNG"),
           ".png")


def write_export(folder: Path, hu16: np.ndarray, thorax: phantoms.Grid, grid: phantoms.Grid,
                 dose4d: np.ndarray, study: str, frame_of_reference: str) -> Path:
    """`thorax_export/` (the module docstring): what a treatment-planning system writes."""
    percent = [round(100.0 * p / phantoms.PHASES) for p in range(phantoms.PHASES)]
    for phase, share in enumerate(percent):
        write_dicom_series(folder, hu16[phase].astype(np.float32), thorax.affine(),
                           study=study, series=uid(1, 200 + phase),
                           frame_of_reference=frame_of_reference,
                           description=f"CT 4D {share}%", series_number=10 + phase,
                           attributes={"NominalPercentageOfRespiratoryPhase": float(share)},
                           prefix=f"CT{phase:02d}_")
    rois = [RoiSpec(name, kind, colour, mask=mask)
            for name, kind, colour, mask in phantoms.thorax_structures(thorax)]
    write_rt_struct(folder / "RS.dcm", rois, thorax.affine(), study=study, series=uid(1, 300),
                    frame_of_reference=frame_of_reference, image_series=uid(1, 200),
                    slices=thorax.shape[2], label="thorax RS")
    write_rt_dose(folder / "RD.dcm", phantoms.dose(grid), grid.affine(), study=study,
                  series=uid(1, 301), frame_of_reference=frame_of_reference,
                  description="planned dose", series_number=30)
    for phase, share in enumerate(percent):
        write_rt_dose(folder / f"RD_phase{phase:02d}.dcm", dose4d[phase], grid.affine(),
                      study=study, series=uid(1, 302), frame_of_reference=frame_of_reference,
                      description="4D dose", instance=phase + 1, series_number=31,
                      attributes={"NominalPercentageOfRespiratoryPhase": float(share)})
    write_rt_plan(folder / "RP.dcm", study=study, series=uid(1, 303),
                  frame_of_reference=frame_of_reference, structure_set=uid(4, 300),
                  isocentre=phantoms.tumour_centre(0))
    return folder


def write_sample_data(folder: str | Path, small: bool = False, progress=print,
                      seed: int = 0) -> list[Path]:
    """Write every demo dataset into `folder`; the paths written. `seed` picks the CTs'
    noise (the anatomy, dose and tables never change)."""
    folder = Path(folder)
    (folder / "tf").mkdir(parents=True, exist_ok=True)
    sizes = SMALL if small else DEFAULT
    written: list[Path] = []

    def done(path: Path, what: str) -> None:
        written.append(path)
        progress(f"  {path}  {what}")

    study = uid(1)
    head = phantoms.centred_grid(sizes.head, HEAD_EXTENT_MM)
    write_dicom_series(folder / "head_ct", head_ct(head, seed), head.affine(), study=study,
                       series=uid(1, 1), frame_of_reference=uid(1, 100),
                       description="head and neck phantom")
    done(folder / "head_ct", f"DICOM CT series {head.shape}")

    thorax = phantoms.centred_grid(sizes.thorax, THORAX_EXTENT_MM)
    # phase by phase into int16: one float32 phase at a time, not a float 4D array
    hu16 = np.empty((phantoms.PHASES,) + thorax.shape, np.int16)
    for phase in range(phantoms.PHASES):
        hu = thorax_ct(thorax, phase, seed)
        hu16[phase] = np.clip(np.round(hu), -32768, 32767)
    thorax_uid = uid(1, 101)
    write_dicom_series(folder / "thorax_ct", hu16[0], thorax.affine(), study=study,
                       series=uid(1, 2), frame_of_reference=thorax_uid,
                       description="thorax phantom, exhale")
    done(folder / "thorax_ct", f"DICOM CT series {thorax.shape}")
    done(write_mha(folder / "thorax_4dct.mha", hu16, thorax.affine(), PHASE_INTERVAL_S),
         f"4D MHA {hu16.shape}")

    grid = dose_grid(sizes.dose_spacing_mm)
    done(write_rt_dose(folder / "thorax_dose.dcm", phantoms.dose(grid), grid.affine(),
                       study=study, series=uid(1, 3), frame_of_reference=thorax_uid),
         f"DICOM RT Dose {grid.shape}, {grid.spacing[0]:g} mm")
    dose4d = np.stack([phantoms.dose(grid, p) for p in range(phantoms.PHASES)])
    done(write_mha(folder / "thorax_dose4d.mha", dose4d, grid.affine(), PHASE_INTERVAL_S),
         f"4D MHA {dose4d.shape}")
    itv = phantoms.itv_mask(thorax).astype(np.uint8)
    done(write_nifti(folder / "thorax_itv.nii.gz", itv, thorax.affine()),
         f"NIfTI {itv.shape}")
    done(write_export(folder / "thorax_export", hu16, thorax, grid, dose4d, study,
                      thorax_uid), "a planning export: 4D CT as 10 series, RT Structure "
                                   "Set, RT Dose (plan and per phase), RT Plan")
    for name in phantoms.COLORMAPS:
        path = folder / "tf" / f"{name}.png"
        _save_png(path, phantoms.colormap(name))
        done(path, "1x256 RGBA")
    return written
