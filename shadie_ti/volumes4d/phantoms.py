"""Deterministic phantoms for the demo and the tests (docs/data.md), in Hounsfield units and Gy.

Coordinates are patient millimetres in DICOM's LPS convention (+x to the
patient's left, +y posterior, +z superior); arrays are indexed [i, j, k] along
x, y, z. Every function takes the voxel-centre coordinates it should be
evaluated at, so the same anatomy can be sampled on a CT grid or on a coarser
dose grid with its own origin. Random detail (vessels, noise) comes from fixed
seeds: the same call gives the same array, byte for byte.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AIR, LUNG, FAT, WATER, CSF, BRAIN_WHITE, BRAIN_GREY, MUSCLE, BLOOD, LIVER = (
    -1000.0, -820.0, -90.0, 0.0, 8.0, 28.0, 40.0, 50.0, 45.0, 60.0)
CANCELLOUS, CORTICAL, TOOTH = 350.0, 1300.0, 2800.0
PHASES = 10


@dataclass(frozen=True)
class Grid:
    """Voxel centres of a regular axis-aligned grid: origin (mm) + index * spacing."""

    shape: tuple[int, int, int]
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float]

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(o + s * np.arange(n, dtype=np.float32)
                     for n, s, o in zip(self.shape, self.spacing, self.origin))  # type: ignore[return-value]

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x, y, z = self.axes()
        return x[:, None, None], y[None, :, None], z[None, None, :]

    def affine(self) -> np.ndarray:
        matrix = np.eye(4)
        matrix[:3, :3] = np.diag(self.spacing)
        matrix[:3, 3] = self.origin
        return matrix


def centred_grid(shape: tuple[int, int, int], extent_mm: tuple[float, float, float],
                 centre: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Grid:
    spacing = tuple(e / n for e, n in zip(extent_mm, shape))
    origin = tuple(c - e / 2 + s / 2 for c, e, s in zip(centre, extent_mm, spacing))
    return Grid(shape, spacing, origin)  # type: ignore[arg-type]


def _ellipsoid(x, y, z, centre, radii) -> np.ndarray:
    """Normalised radius: < 1 inside the ellipsoid."""
    return (((x - centre[0]) / radii[0]) ** 2 + ((y - centre[1]) / radii[1]) ** 2
            + ((z - centre[2]) / radii[2]) ** 2)


def _ellipse(x, y, centre, radii) -> np.ndarray:
    return ((x - centre[0]) / radii[0]) ** 2 + ((y - centre[1]) / radii[1]) ** 2


def _tube(x, y, z, start, end, radius) -> tuple[tuple[slice, ...], np.ndarray]:
    """Points within `radius` of the segment start-end, evaluated only in the segment's
    bounding box: (the box as index slices, the mask inside it)."""
    p0 = np.asarray(start, np.float32)
    p1 = np.asarray(end, np.float32)
    box = []
    for axis, coords in enumerate((x.ravel(), y.ravel(), z.ravel())):
        lo = min(p0[axis], p1[axis]) - radius
        hi = max(p0[axis], p1[axis]) + radius
        box.append(slice(int(np.searchsorted(coords, lo)), int(np.searchsorted(coords, hi))))
    bx, by, bz = box
    x, y, z = x[bx], y[:, by], z[:, :, bz]
    d = p1 - p0
    t = ((x - p0[0]) * d[0] + (y - p0[1]) * d[1] + (z - p0[2]) * d[2]) / float(d @ d)
    t = np.clip(t, 0.0, 1.0)
    inside = ((x - p0[0] - t * d[0]) ** 2 + (y - p0[1] - t * d[1]) ** 2
              + (z - p0[2] - t * d[2]) ** 2) < radius ** 2
    return tuple(box), inside


def _noise(shape, seed: int, sigma: float) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, sigma, shape).astype(np.float32)


# ---------------------------------------------------------------------- head and neck


def head_ct(grid: Grid, noise: float = 8.0) -> np.ndarray:
    """A head-and-neck CT in HU: air, skin, fat, muscle, skull, brain, ventricles,
    eyes in their orbits, nose, ears, sinuses, teeth, mandible, spine and trachea."""
    x, y, z = grid.mesh()
    hu = np.full(grid.shape, AIR, np.float32)
    # neck: a soft-tissue cylinder below the skull base, with spine and trachea
    neck = _ellipse(x, y, (0, 10), (58, 62))
    below = z < -30
    hu[(neck < 1) & below] = MUSCLE
    hu[(neck >= 0.80) & (neck < 1) & below] = FAT
    hu[(neck >= 0.95) & (neck < 1) & below] = 30.0
    vertebra = (_ellipse(x, y, (0, 32), (13, 12)) < 1) & (z < 0)
    hu[vertebra] = CANCELLOUS
    hu[vertebra & (np.sin(z / 4.5) > 0.85)] = 80.0  # intervertebral discs
    hu[(_ellipse(x, y, (0, 50), (6, 6)) < 1) & (z < 0)] = CSF  # spinal canal
    hu[(_ellipse(x, y, (0, -28), (8, 7)) < 1) & (z < -20)] = AIR  # trachea
    # face: soft tissue in front of and below the cranium, with skin and fat layers
    face = _ellipsoid(x, y, z, (0, -42, -8), (52, 54, 50))
    hu[face < 1] = 30.0
    hu[face < 0.93] = FAT
    hu[face < 0.85] = MUSCLE
    nose = _ellipsoid(x, y, z, (0, -96, 2), (11, 16, 22))
    hu[nose < 1] = 30.0
    hu[_ellipsoid(x, y, z, (0, -84, 2), (6, 14, 15)) < 1] = AIR  # nostrils, nasal cavity
    for side in (-1, 1):
        hu[_ellipsoid(x, y, z, (side * 74, 6, 22), (6, 13, 22)) < 1] = 30.0  # ears
    # cranium: skin, fat, skull (cortical tables around a diploe), brain
    centre, radii = (0.0, 4.0, 45.0), (72.0, 90.0, 72.0)
    r = _ellipsoid(x, y, z, centre, radii)
    hu[r < 1] = 30.0
    hu[r < 0.95] = FAT
    hu[r < 0.90] = CORTICAL
    hu[r < 0.85] = 650.0
    hu[r < 0.80] = CORTICAL
    hu[r < 0.76] = BRAIN_GREY
    hu[_ellipsoid(x, y, z, centre, (54, 70, 54)) < 1] = BRAIN_WHITE
    # facial skeleton: a shell of bone under the face's soft tissue, above the jaw
    bone = _ellipsoid(x, y, z, (0, -40, -2), (44, 46, 38))
    hu[(bone > 0.78) & (bone < 1) & (z > -30)] = CORTICAL
    for side in (-1, 1):
        hu[_ellipsoid(x, y, z, (side * 9, 8, 50), (5, 24, 10)) < 1] = CSF  # lateral ventricles
        # orbits cut through the bone, the eyes inside them
        hu[_ellipsoid(x, y, z, (side * 30, -70, 20), (17, 20, 15)) < 1] = FAT
        hu[_ellipsoid(x, y, z, (side * 30, -76, 20), (12, 12, 12)) < 1] = 12.0
        hu[_ellipsoid(x, y, z, (side * 30, -87, 20), (4, 2, 4)) < 1] = 90.0  # the lens
        hu[_ellipsoid(x, y, z, (side * 24, -52, -8), (14, 16, 14)) < 1] = AIR  # maxillary
    hu[_ellipsoid(x, y, z, (0, -74, 58), (16, 7, 9)) < 1] = AIR  # frontal sinus
    hu[_ellipsoid(x, y, z, (0, -58, 5), (8, 20, 14)) < 1] = AIR  # nasal cavity
    # mandible: a U of bone; teeth: an arc of small dense columns above it
    jaw = _ellipse(x, y, (0, -40), (38, 42))
    arc = (jaw > 0.75) & (jaw < 1.05) & (y < -25)
    hu[arc & (z > -55) & (z < -42)] = CORTICAL
    for angle in np.linspace(-1.2, 1.2, 14):
        tx, ty = 34 * np.sin(angle), -40 - 38 * np.cos(angle)
        hu[(_ellipse(x, y, (tx, ty), (3.5, 3.5)) < 1) & (z > -42) & (z < -30)] = TOOTH
    hu += _noise(grid.shape, seed=1, sigma=noise) * (hu > AIR + 1)
    return hu


# ---------------------------------------------------------------------- thorax


def breathing(phase: float) -> float:
    """0 at full exhale (phase 0), 1 at full inhale (phase 5), over 10 phases."""
    return float((1.0 - np.cos(2.0 * np.pi * phase / PHASES)) / 2.0)


def tumour_centre(phase: float) -> tuple[float, float, float]:
    """The tumour in the right lower lobe moves 12 mm inferior and 3 mm posterior at inhale."""
    s = breathing(phase)
    return (-72.0, 8.0 + 3.0 * s, 20.0 - 12.0 * s)


TUMOUR_RADIUS = 16.0
TUMOUR_HU = 38.0  # soft tissue, distinct from blood (45) and muscle (50)


def _vessels(seed: int) -> list[tuple[tuple[float, ...], tuple[float, ...], float]]:
    """Branching pulmonary vessels from each hilum: (start, end, radius) segments."""
    rng = np.random.default_rng(seed)
    segments = []
    for side in (-1, 1):
        hilum = np.array([side * 35.0, 5.0, 30.0])
        for _ in range(9):
            direction = rng.normal(size=3) * np.array([0.6, 0.8, 1.0])
            direction[0] = side * abs(direction[0]) + side * 0.6
            direction /= np.linalg.norm(direction)
            end = hilum + direction * rng.uniform(45, 80)
            segments.append((tuple(hilum), tuple(end), float(rng.uniform(2.5, 4.0))))
            for _ in range(2):
                twig = direction + rng.normal(size=3) * 0.5
                twig /= np.linalg.norm(twig)
                segments.append((tuple(end), tuple(end + twig * rng.uniform(20, 35)),
                                 float(rng.uniform(1.2, 2.0))))
    return segments


def thorax_ct(grid: Grid, phase: float, noise: float = 8.0) -> np.ndarray:
    """One breathing phase of a thorax CT in HU: body, lungs with vessels, ribs, spine,
    sternum, heart, aorta, diaphragm with the liver below, and a tumour."""
    x, y, z = grid.mesh()
    s = breathing(phase)
    hu = np.full(grid.shape, AIR, np.float32)
    expand = 1.0 + 0.04 * s  # the chest wall rises at inhale
    body = _ellipse(x, y, (0, 0), (165 * expand, 115 * expand)) + 0 * z
    hu[body < 1] = MUSCLE
    hu[(body >= 0.82) & (body < 1)] = FAT
    hu[(body >= 0.97) & (body < 1)] = 30.0
    # diaphragm dome: moves down 18 mm at inhale; the liver fills what is below it
    dome = -55.0 - 18.0 * s + 35.0 * (1.0 - np.minimum((x ** 2 + y ** 2) / 110.0 ** 2, 1.0))
    below = z < dome
    lungs = np.zeros(grid.shape, bool)
    for side in (-1, 1):
        lungs |= _ellipsoid(x, y, z, (side * 72 * expand, 5, 25), (58 * expand, 78 * expand,
                                                                   120)) < 1
    lungs &= ~below
    hu[lungs] = LUNG - 40.0 * s
    hu[below & (body < 0.8)] = LIVER
    for start, end, radius in _vessels(seed=7):
        box, inside = _tube(x, y, z, start, end, radius)
        hu[box][inside & lungs[box]] = BLOOD
    # mediastinum: heart, aorta
    heart = _ellipsoid(x, y, z, (15, -25, -10 - 6 * s), (52, 45, 55)) < 1
    hu[heart] = MUSCLE
    hu[_ellipsoid(x, y, z, (15, -25, -10 - 6 * s), (38, 32, 40)) < 1] = BLOOD
    hu[(_ellipse(x, y, (8, 35), (13, 13)) < 1) & (z > -80) & (z < 90)] = BLOOD  # aorta
    # spine (cortical ring around cancellous bone), spinal canal, sternum, ribs
    spine = _ellipse(x, y, (0, 78), (20, 18)) + 0 * z
    hu[spine < 1] = CORTICAL
    hu[spine < 0.7] = CANCELLOUS
    hu[(spine < 0.7) & (np.sin(z / 6.0) > 0.9)] = 80.0  # discs
    hu[np.broadcast_to(_ellipse(x, y, (0, 102), (8, 8)) < 1, grid.shape)] = CSF
    sternum = (np.abs(x) < 14) & (np.abs(y + 105 * expand) < 6) & (np.abs(z) < 90)
    hu[sternum] = 700.0
    for level in np.arange(-120.0, 140.0, 24.0):
        rib_z = level + 4.0 * s
        ring = _ellipse(x, y, (0, 0), (150 * expand, 102 * expand))
        rib = (np.abs(ring - 1.0) < 0.06) & (np.abs(z - rib_z - 0.15 * y) < 5.0) & (y > -95)
        hu[rib] = CORTICAL
    # the tumour: soft tissue in the right lower lobe
    hu[_ellipsoid(x, y, z, tumour_centre(phase), (TUMOUR_RADIUS,) * 3) < 1] = TUMOUR_HU
    hu += _noise(grid.shape, seed=100 + int(phase), sigma=noise) * (hu > AIR + 1)
    return hu


def itv_mask(grid: Grid) -> np.ndarray:
    """The internal target volume: 1 inside the union of the tumour over all phases."""
    x, y, z = grid.mesh()
    mask = np.zeros(grid.shape, bool)
    for phase in range(PHASES):
        mask |= _ellipsoid(x, y, z, tumour_centre(phase), (TUMOUR_RADIUS,) * 3) < 1
    return mask.astype(np.float32)


def thorax_structures(grid: Grid) -> list[tuple[str, str, tuple[int, int, int], np.ndarray]]:
    """What a planner contours on the exhale phase (phase 0): (name, RTROIInterpretedType,
    display colour, mask) of the body, the lungs, the spinal cord, the GTV (the tumour at
    exhale) and the ITV (its union over the phases)."""
    x, y, z = grid.mesh()
    body = np.broadcast_to(_ellipse(x, y, (0, 0), (165, 115)) < 1, grid.shape)
    dome = -55.0 + 35.0 * (1.0 - np.minimum((x ** 2 + y ** 2) / 110.0 ** 2, 1.0))
    lungs = np.zeros(grid.shape, bool)
    for side in (-1, 1):
        lungs |= _ellipsoid(x, y, z, (side * 72, 5, 25), (58, 78, 120)) < 1
    lungs &= z >= dome
    cord = np.broadcast_to(_ellipse(x, y, (0, 102), (8, 8)) < 1, grid.shape)
    gtv = _ellipsoid(x, y, z, tumour_centre(0), (TUMOUR_RADIUS,) * 3) < 1
    return [("BODY", "EXTERNAL", (0, 255, 0), np.array(body)),
            ("LUNGS", "ORGAN", (0, 128, 255), lungs),
            ("SPINAL_CORD", "ORGAN", (255, 255, 0), np.array(cord)),
            ("GTV", "GTV", (255, 0, 0), gtv),
            ("ITV", "CTV", (255, 128, 0), itv_mask(grid) > 0.5)]


# ---------------------------------------------------------------------- dose

GANTRY_ANGLES = (0.0, 72.0, 144.0, 216.0, 288.0)
PRESCRIPTION_GY = 60.0


def dose(grid: Grid, phase: float | None = None, field_mm: float = 56.0,
         penumbra_mm: float = 3.5) -> np.ndarray:
    """Five coplanar beams aimed at the mean tumour position, with error-function
    penumbra and exponential attenuation, scaled to 60 Gy at the isocentre.

    With `phase`, the dose as computed on that phase's CT: it shifts with a third of
    the tumour's motion (what a 4D dose calculation shows around a moving target).
    """
    from scipy.special import erf

    x, y, z = grid.mesh()
    iso = np.mean([tumour_centre(p) for p in range(PHASES)], axis=0)
    if phase is not None:
        iso = iso + (np.array(tumour_centre(phase)) - iso) / 3.0
    dx, dy, dz = x - iso[0], y - iso[1], z - iso[2]
    total = np.zeros(grid.shape, np.float32)
    half = field_mm / 2.0
    sigma = penumbra_mm * np.sqrt(2.0)
    for angle in np.radians(GANTRY_ANGLES):
        beam = np.array([np.sin(angle), -np.cos(angle)])  # direction the beam travels
        depth = dx * beam[0] + dy * beam[1] + 0 * dz  # along the beam, 0 at the isocentre
        lateral = -dx * beam[1] + dy * beam[0]
        profile = (0.25 * (erf((half - np.abs(lateral)) / sigma) + 1.0)
                   * (erf((half - np.abs(dz)) / sigma) + 1.0))
        attenuation = np.exp(-0.004 * (depth + 150.0))
        total += (profile * attenuation).astype(np.float32)
    at_iso = len(GANTRY_ANGLES) * np.exp(-0.004 * 150.0) * (0.25 * (erf(half / sigma) + 1) ** 2)
    return (total * (PRESCRIPTION_GY / at_iso)).astype(np.float32)


# ---------------------------------------------------------------------- tables


def colormap(name: str, size: int = 256) -> np.ndarray:
    """(size, 4) RGBA in [0, 1]: 'bone' (a transfer function), 'jet', 'hot', 'gray'."""
    x = np.linspace(0.0, 1.0, size)
    if name == "gray":
        rgb = np.stack([x, x, x], axis=1)
        alpha = np.ones(size)
    elif name == "jet":
        rgb = np.clip(np.stack([1.5 - np.abs(4 * x - 3), 1.5 - np.abs(4 * x - 2),
                                1.5 - np.abs(4 * x - 1)], axis=1), 0, 1)
        alpha = np.ones(size)
    elif name == "hot":
        rgb = np.clip(np.stack([3 * x, 3 * x - 1, 3 * x - 2], axis=1), 0, 1)
        alpha = np.ones(size)
    elif name == "bone":
        # soft tissue faint and reddish at the bottom of the table, bone white and opaque at
        # the top: the classic CT transfer function, meant for the middle of the HU window
        t = np.clip((x - 0.25) / 0.75, 0, 1)
        rgb = np.stack([0.75 + 0.25 * t, 0.45 + 0.52 * t, 0.35 + 0.55 * t], axis=1)
        alpha = np.where(x < 0.25, 0.0, 0.02 + 0.6 * t ** 2)
    else:
        raise ValueError(f"unknown colormap {name!r} (bone, jet, hot, gray)")
    return np.concatenate([rgb, alpha[:, None]], axis=1).astype(np.float32)


COLORMAPS = ("bone", "jet", "hot", "gray")
