"""RT Structure Sets (docs/data.md, "Structures"): the ROIs a planning system draws as
contours (body, lungs, GTV, ITV, PTV, organs at risk), as volumes a shader queries.

`read(path)` reads the structure set: each ROI's number, name, interpreted type, display
colour and closed planar contours (patient millimetres), and the image series its
contours were drawn on. `rasterise(roi, affine, shape)` turns an ROI into a mask on an
image grid, and `signed_distance(mask, spacing)` into the signed distance in mm
(negative inside), which `data3d('RS.dcm', roi='ITV')` reads:

1. each contour lies on a slice of the grid: its points, in voxel coordinates, have one
   slice coordinate k, within `SLICE_TOLERANCE` of a whole number (of a slice step);
   a contour between slices, or on a plane the grid's slices are not parallel to, is an
   error naming the ROI and the contour's position;
2. on its slice, a voxel is inside when its centre is inside an odd number of the
   slice's contours (the even-odd rule DICOM implies: a contour inside another is a
   hole, one inside a hole an island), by `fill_slice`: a scanline form of the crossing
   test of W. R. Franklin's pnpoly (scikit-image's `point_in_polygon`), half-open so a
   centre on a contour's edge counts on one side only (a square drawn through voxel
   centres fills its area, not its area plus a rim); the voxels equal scikit-image's
   `draw.polygon` wherever no voxel centre lies on an edge (tests/test_clinical_exports.py;
   docs/data.md, "Structures", says why we do not call it);
3. the signed distance is SciPy's exact Euclidean distance transform in millimetres
   (`distance_transform_edt` with the grid's spacing), from each voxel outside to the
   nearest voxel inside, and, negated, from each voxel inside to the nearest outside: the
   0 level lies halfway between, on the boundary the mask draws.

Without the image the contours were drawn on, `own_grid(rois, spacing)` makes an axial
grid around the ROI: `spacing` mm in plane, the contours' own slice step, and a margin
of `MARGIN_MM` around the ROI. Imports NumPy, SciPy and pydicom only (and, of this room,
what pydicom raises on a damaged file, `dicom_slices.pydicom_errors`, and whether a file
was cut short, `dicom_header.cut_short`).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

RT_STRUCTURE_SET_STORAGE = "1.2.840.10008.5.1.4.1.1.481.3"
#: a contour's points may leave their slice by this share of the slice step
SLICE_TOLERANCE = 0.05
#: the margin of a grid made around an ROI (`own_grid`), mm
MARGIN_MM = 10.0
#: sub-points per voxel side of a fractional mask (`rasterise(fraction=True)`)
FRACTION_SAMPLES = 8
#: contours whose positions along their normal differ by less than this (mm) lie on one
#: plane (`contour_planes`)
PLANE_TOLERANCE_MM = 1e-3
#: a contour's points may leave its plane by this much (mm) before it is not planar
PLANAR_TOLERANCE_MM = 0.05


class StructureError(ValueError):
    """A structure set that cannot give the ROI asked for: one line for the user."""


@dataclass
class Roi:
    number: int
    name: str
    kind: str = ""  # RTROIInterpretedType: EXTERNAL, ORGAN, GTV, CTV, PTV, ...
    colour: tuple[int, int, int] | None = None
    #: the closed planar contours, each (N, 3) points in patient millimetres (those of a
    #: structure set's ROI are read when `StructureSet.find` gives it)
    contours: list[np.ndarray] = field(default_factory=list)
    #: contours of other types (POINT, OPEN_PLANAR): they bound no volume
    others: int = 0
    #: its items of the file's ROIContourSequence, and whether their contours are read
    #: into `contours` (a structure set's ROIs: when `StructureSet.find` gives them)
    items: list = field(default_factory=list, repr=False, compare=False)
    read: bool = True


@dataclass
class StructureSet:
    path: Path
    rois: list[Roi]
    frame_of_reference: str
    #: the SeriesInstanceUID of the images the contours were drawn on ('' if none named)
    series_uid: str
    label: str
    #: the SOPInstanceUIDs of that series' images the structure set lists
    #: (RTReferencedSeriesSequence's ContourImageSequence: every plane it was drawn on)
    series_images: frozenset[str] = frozenset()

    def find(self, name: str) -> Roi:
        """The ROI called `name` (then without case, then the ROI numbered `name`); an
        error listing the ROIs if none."""
        exact = [r for r in self.rois if r.name == name]
        loose = exact or [r for r in self.rois if r.name.casefold() == name.casefold()] or \
            [r for r in self.rois if name.strip().isdigit() and r.number == int(name)]
        if len(loose) == 1:
            return self.with_contours(loose[0])
        names = ", ".join(f"{r.number} '{r.name}'" for r in self.rois) or "none"
        if loose:
            raise StructureError(f"{self.path}: error: {len(loose)} ROIs are called {name!r}: "
                                 f"numbers {', '.join(str(r.number) for r in loose)}; name "
                                 f"one by its number (roi='{loose[0].number}')")
        raise StructureError(f"{self.path}: error: no ROI {name!r} in this structure set (its "
                             f"ROIs: {names})")

    @functools.cached_property
    def _contour_images(self) -> dict[str, object]:
        """Each image the contours name (ContourImageSequence), by SOPInstanceUID: the
        first contour that names it (its data not parsed yet)."""
        found: dict[str, object] = {}
        try:
            for roi in self.rois:
                for item in roi.items:
                    for contour in item.get("ContourSequence", []):
                        for image in contour.get("ContourImageSequence", []):
                            found.setdefault(str(image.get("ReferencedSOPInstanceUID", "")
                                                 or ""), contour)
        except _unreadable() as err:
            raise StructureError(f"{self.path}: error: cannot read the structure set "
                                 f"({err})") from None
        found.pop("", None)
        return found

    @property
    def image_sops(self) -> frozenset[str]:
        """The SOPInstanceUIDs of the images the contours name (ContourImageSequence)."""
        return frozenset(self._contour_images)

    @property
    def named_images(self) -> frozenset[str]:
        """The images the structure set was drawn on, by SOPInstanceUID: the series' list,
        and the images its contours name."""
        return self.series_images | self.image_sops

    def image_planes(self, sops: Iterable[str]) -> dict[str, float | None]:
        """Where the images `sops` lay: the plane (patient z, mm) of a contour that names
        each, None for an image no contour names (so its plane is not known here)."""
        planes: dict[str, float | None] = {}
        for sop in sops:
            contour = self._contour_images.get(sop)
            try:
                data = _contour_data(contour) if contour is not None else np.zeros(0)
            except _unreadable() as err:
                raise StructureError(f"{self.path}: error: cannot read the structure set "
                                     f"({err})") from None
            planes[sop] = float(data[2]) if data.size >= 3 and np.isfinite(data[2]) else None
        return planes

    def with_contours(self, roi: Roi) -> Roi:
        """`roi` with its contours read from the file (once: a thorax's many ROIs are not
        read for the one asked for)."""
        if not roi.read:
            roi.contours, roi.others = [], 0
            try:
                for item in roi.items:
                    _read_contours(roi, item)
            except _unreadable() as err:
                raise StructureError(f"{self.path}: error: cannot read the structure set "
                                     f"({err})") from None
            roi.read = True
        return roi


def is_structure_set(ds) -> bool:
    return str(ds.get("SOPClassUID", "")) == RT_STRUCTURE_SET_STORAGE


def read(path: Path) -> StructureSet:
    """The structure set in the file at `path`."""
    import pydicom

    from .dicom_header import cut_short

    try:
        ds = pydicom.dcmread(path)
    except Exception as err:  # noqa: BLE001 - any reason pydicom gives: one line
        raise StructureError(f"{path}: error: not a readable DICOM file ({err})") from None
    if (why := cut_short(path)) is not None:  # pydicom reads the contours that are there
        raise StructureError(f"{path}: error: not a readable DICOM file, perhaps truncated "
                             f"({why})")
    if not is_structure_set(ds):
        raise StructureError(f"{path}: error: not an RT Structure Set "
                             f"({ds.get('SOPClassUID', 'no SOPClassUID')})")
    try:
        return _structures(ds, path)
    except _unreadable() as err:
        raise StructureError(f"{path}: error: cannot read the structure set ({err})") from None


def _unreadable() -> tuple[type[BaseException], ...]:
    """What pydicom raises on a damaged file, also while it parses an element it read
    lazily (`dicom_slices.pydicom_errors`): a structure set's error, never a traceback."""
    from .dicom_slices import pydicom_errors

    return pydicom_errors()


def _structures(ds, path: Path) -> StructureSet:
    rois: dict[int, Roi] = {}
    for item in ds.get("StructureSetROISequence", []):
        number = int(item.ROINumber)
        rois[number] = Roi(number, str(item.get("ROIName", "") or f"ROI {number}"))
    for item in ds.get("RTROIObservationsSequence", []):
        number = int(item.get("ReferencedROINumber", -1))
        if number in rois:
            rois[number].kind = str(item.get("RTROIInterpretedType", "") or "")
    for item in ds.get("ROIContourSequence", []):
        number = int(item.ReferencedROINumber)
        roi = rois.setdefault(number, Roi(number, f"ROI {number}"))
        colour = item.get("ROIDisplayColor")
        if colour is not None and len(colour) == 3:
            roi.colour = tuple(int(c) for c in colour)  # type: ignore[assignment]
        roi.items.append(item)  # its contours: read by `find` for the ROI asked for
        roi.read = False
    series_uid = ""
    frame_of_reference = ""
    listed: set[str] = set()
    for reference in ds.get("ReferencedFrameOfReferenceSequence", []):
        frame_of_reference = frame_of_reference or str(
            reference.get("FrameOfReferenceUID", "") or "")
        for study in reference.get("RTReferencedStudySequence", []):
            for series in study.get("RTReferencedSeriesSequence", []):
                uid = str(series.get("SeriesInstanceUID", "") or "")
                series_uid = series_uid or uid
                if uid == series_uid:
                    listed.update(str(image.get("ReferencedSOPInstanceUID", "") or "")
                                  for image in series.get("ContourImageSequence", []))
    label = str(ds.get("StructureSetLabel", "") or ds.get("SeriesDescription", "") or "")
    return StructureSet(path, sorted(rois.values(), key=lambda r: r.number),
                        frame_of_reference, series_uid, label, frozenset(listed - {""}))


def _read_contours(roi: Roi, item) -> None:
    """The contours of one ROIContourSequence item into `roi`."""
    for contour in item.get("ContourSequence", []):
        kind = str(contour.get("ContourGeometricType", "CLOSED_PLANAR"))
        data = _contour_data(contour)
        if not np.isfinite(data).all():
            raise ValueError(f"a contour of ROI {roi.name!r} has a point that is not a "
                             f"finite number")
        if kind != "CLOSED_PLANAR" or data.size < 9 or data.size % 3:
            roi.others += 1
            continue
        roi.contours.append(data.reshape(-1, 3))


def no_volume_text(roi: Roi) -> str:
    """What an ROI without closed contours is, in one phrase (every command says it so)."""
    if roi.others:
        return (f"ROI '{roi.name}' has no closed contours (only {roi.others} point or open "
                f"contours): it bounds no volume")
    return f"ROI '{roi.name}' has no contours: it bounds no volume"


def rasterise(roi: Roi, affine: np.ndarray, shape: tuple[int, int, int],
              where: Path, fraction: bool = False, samples: int = FRACTION_SAMPLES
              ) -> np.ndarray:
    """Steps 1-2: the ROI as a boolean mask (X, Y, Z) on the grid of `affine`; with
    `fraction`, the share of each voxel inside (float32): `samples` x `samples` points in
    plane per voxel (`fill_fraction`), the voxel's slab of its contour plane whole along
    the slices. A contour on a plane beyond the grid's slices, or reaching beyond its
    rows and columns, is an error naming the ROI and the plane: dropping it would make a
    smaller ROI without a word."""
    if not roi.contours:
        raise StructureError(f"{where}: error: {no_volume_text(roi)}")
    to_voxel = np.linalg.inv(affine)
    mask = np.zeros(shape, np.float32 if fraction else bool)
    on_slice: dict[int, list[np.ndarray]] = {}
    for points in roi.contours:
        voxels = (to_voxel @ np.column_stack([points, np.ones(len(points))]).T)[:3].T
        k = voxels[:, 2]
        slice_index = int(round(float(np.mean(k))))
        if np.abs(k - slice_index).max() > SLICE_TOLERANCE:
            step = float(np.linalg.norm(affine[:3, 2]))
            at = points[int(np.abs(k - slice_index).argmax())]
            raise StructureError(
                f"{where}: error: a contour of ROI '{roi.name}' is not on a slice of the "
                f"image: its point ({at[0]:.2f}, {at[1]:.2f}, {at[2]:.2f}) mm lies "
                f"{abs(k - slice_index).max() * step:.3g} mm off slice {slice_index} "
                f"(slices {step:.4g} mm apart)")
        plane = f"the plane z = {float(np.mean(points[:, 2])):.2f} mm"
        if not 0 <= slice_index < shape[2]:
            raise StructureError(
                f"{where}: error: a contour of ROI '{roi.name}' on {plane} lies beyond the "
                f"grid's {shape[2]} slices (slice {slice_index}): the grid does not hold it")
        low, high = voxels[:, :2].min(axis=0), voxels[:, :2].max(axis=0)
        beyond = np.maximum(-0.5 - low, high - (np.array(shape[:2]) - 0.5))
        if beyond.max() > SLICE_TOLERANCE:
            raise StructureError(
                f"{where}: error: a contour of ROI '{roi.name}' on {plane} reaches "
                f"{float(beyond.max()):.3g} voxels beyond the grid's {shape[0]} x {shape[1]} "
                f"voxels in plane: the grid does not hold it")
        on_slice.setdefault(slice_index, []).append(voxels[:, :2])
    for slice_index, polygons in on_slice.items():
        mask[:, :, slice_index] = fill_fraction(polygons, shape[:2], samples) if fraction \
            else fill_slice(polygons, shape[:2])
    return mask


def fill_fraction(polygons: list[np.ndarray], shape: tuple[int, int], samples: int
                  ) -> np.ndarray:
    """The share of each voxel (i, j) inside an odd number of `polygons` (voxel
    coordinates, as `fill_slice` takes them), float32: `fill_slice` on a grid `samples`
    times finer over the polygons' box, each fine cell's centre counted. Voxel i spans
    [i - 1/2, i + 1/2]; its fine centres lie at i - 1/2 + (b + 1/2) / samples, which the
    finer grid numbers i * samples + b: a coordinate x is (x - lo + 1/2) samples - 1/2
    there. Exact for any region whose boundary crosses no fine centre; else within one
    fine cell's share (1 / samples^2) per crossing."""
    out = np.zeros(shape, np.float32)
    every = np.concatenate(polygons)
    lo = np.maximum(np.floor(every.min(axis=0)).astype(int) - 1, 0)
    hi = np.minimum(np.ceil(every.max(axis=0)).astype(int) + 2, np.array(shape))
    box = hi - lo
    if (box <= 0).any():
        return out
    fine = fill_slice([(np.asarray(p, np.float64) - lo + 0.5) * samples - 0.5
                       for p in polygons], (int(box[0]) * samples, int(box[1]) * samples))
    share = fine.reshape(box[0], samples, box[1], samples).mean(axis=(1, 3), dtype=np.float64)
    out[lo[0]:hi[0], lo[1]:hi[1]] = share
    return out


def fill_slice(polygons: list[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """The voxels (i, j) of an `shape` grid whose centres lie inside an odd number of
    `polygons` (each (N, 2) voxel coordinates i, j; closed, the last point joining the
    first): a ray from the centre towards +j crosses their edges an odd number of times,
    an edge crossing row i when min(i0, i1) <= i < max(i0, i1) and the centre's j is
    below the crossing's. Each row's crossings are found at once, so the cost is the
    edges times the rows they span, not the voxels times the edges."""
    rows_n, cols_n = shape
    toggles = np.zeros((rows_n, cols_n + 1), np.int32)
    for polygon in polygons:
        a = np.asarray(polygon, np.float64)
        b = np.roll(a, -1, axis=0)
        low, high = np.minimum(a[:, 0], b[:, 0]), np.maximum(a[:, 0], b[:, 0])
        first = np.maximum(np.ceil(low), 0).astype(np.int64)
        last = np.minimum(np.ceil(high) - 1, rows_n - 1).astype(np.int64)
        count = np.maximum(last - first + 1, 0)
        if not count.any():
            continue
        edge = np.repeat(np.arange(len(a)), count)
        row = first[edge] + np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count,
                                                                     count)
        a0, b0 = a[edge], b[edge]
        crossing = (b0[:, 1] - a0[:, 1]) * (row - a0[:, 0]) / (b0[:, 0] - a0[:, 0]) + a0[:, 1]
        # the centres j < crossing are toggled: +1 at 0, -1 at ceil(crossing)
        end = np.clip(np.ceil(crossing), 0, cols_n).astype(np.int64)
        np.add.at(toggles, (row, np.zeros_like(row)), 1)
        np.add.at(toggles, (row, end), 1)
    return (np.cumsum(toggles[:, :cols_n], axis=1) & 1).astype(bool)


def _contour_data(contour) -> np.ndarray:
    """A contour's ContourData as float64, parsed from the file's bytes at once (pydicom's
    value turns each number into a Python object: 4 s for a thorax's structures)."""
    element = contour.get_item(0x30060050)
    if element is None:
        return np.zeros(0, np.float64)
    raw = getattr(element, "value", None)
    if isinstance(raw, (bytes, bytearray)):
        text = bytes(raw).strip(b" \x00")
        return np.asarray(text.split(b"\\"), dtype=np.bytes_).astype(np.float64) \
            if text else np.zeros(0, np.float64)
    values = contour.ContourData
    return np.asarray([float(v) for v in values] if values is not None else [], np.float64)


def check_boundary(mask: np.ndarray, where: Path, name: str) -> None:
    """A `StructureError` unless the ROI has a boundary on the grid to measure from: it
    covers some voxels, and not all."""
    if not mask.any():
        raise StructureError(f"{where}: error: ROI '{name}' covers no voxel of the grid (its "
                             f"contours lie outside the image, or between its voxels)")
    if mask.all():
        raise StructureError(f"{where}: error: ROI '{name}' covers the whole grid: it has no "
                             f"boundary to measure a distance from")


def signed_distance(mask: np.ndarray, spacing: tuple[float, float, float],
                    where: Path, name: str) -> np.ndarray:
    """Step 3: mm from the boundary, negative inside (float32). SciPy's transforms, by
    `outside_distance` (a tumour's ROI needs no SciPy: 0.4 s of import)."""
    check_boundary(mask, where, name)
    distance = outside_distance(mask, spacing).astype(np.float32)
    # inside, the nearest voxel outside lies within the ROI's box grown by one voxel:
    # the transform of that box is the whole grid's there (and the ROI is small)
    box = tuple(slice(max(int(w.min()) - 1, 0), int(w.max()) + 2) for w in np.nonzero(mask))
    part = mask[box]
    # mm to the nearest voxel outside: `distance_transform_edt(part, sampling=spacing)`
    inside = outside_distance(~part, spacing).astype(np.float32)
    distance[box][part] = -inside[part]
    return distance


#: `outside_distance` takes the minimum over the mask's box itself where the box is at
#: most this many voxels across on its narrowest axis (a tumour's ROI), else SciPy's
#: transform (an organ's): each voxel of that axis costs a pass over the grid
SMALL_BOX = 32
#: float64 values in one slab of `outside_distance`'s last pass (512 KiB: it stays in the
#: cache while the box's voxels are taken in turn)
CHUNK_VALUES = 1 << 16


def outside_distance(mask: np.ndarray, spacing: Sequence[float]) -> np.ndarray:
    """mm from each voxel's centre to the nearest centre of a voxel of `mask` (0 on the
    mask), float64: `scipy.ndimage.distance_transform_edt(~mask, sampling=spacing)`.

    Where the mask's box is narrow on one axis (SMALL_BOX), the same minimum is taken
    directly, one axis at a time over the box's voxels (the squared distance is a sum
    over the axes, so the minimum separates): for a tumour on a thorax CT a third to a
    fifth of SciPy's time, which finds each voxel's nearest one over the whole grid.
    Exact: the same sums of the same squares."""
    nonzero = np.nonzero(mask)
    lo = np.array([int(w.min()) for w in nonzero])
    hi = np.array([int(w.max()) + 1 for w in nonzero])
    extent = hi - lo
    if int(extent.min()) > SMALL_BOX:
        from scipy.ndimage import distance_transform_edt

        return distance_transform_edt(~mask, sampling=spacing)
    # axes in the order of the passes: the narrowest last (its pass spans the grid)
    order = [int(a) for a in np.argsort(-extent, kind="stable")]
    m = np.transpose(mask, order)[tuple(slice(lo[a], hi[a]) for a in order)]
    n = [mask.shape[a] for a in order]
    w = [float(spacing[a]) for a in order]
    start = [int(lo[a]) for a in order]

    def squares(axis: int, count: int) -> np.ndarray:
        """(w (x - s))^2 for x along the whole axis (rows) and s along the box (columns)."""
        x = np.arange(n[axis], dtype=np.float64)[:, None]
        s = np.arange(start[axis], start[axis] + count, dtype=np.float64)[None, :]
        return (w[axis] * (x - s)) ** 2

    b0, b1, b2 = m.shape
    # pass 1, the widest axis: along it, the nearest mask voxel of each line of the box
    d0 = squares(0, b0)  # (n0, b0)
    f = np.full((n[0], b1, b2), np.inf)
    for k in range(b0):
        f = np.minimum(f, np.where(m[k][None], d0[:, k, None, None], np.inf))
    # pass 2: over the box's voxels of the second axis, for every voxel of the first two
    d1 = squares(1, b1)  # (n1, b1)
    g = np.full((n[0], n[1], b2), np.inf)
    for k in range(b1):
        g = np.minimum(g, f[:, k, None, :] + d1[None, :, k, None])
    # pass 3: over the box's voxels of the narrowest axis, for every voxel of the grid
    d2 = squares(2, b2)  # (n2, b2)
    out = np.empty(n)
    rows = max(1, CHUNK_VALUES // (n[1] * n[2]))  # a slab that stays in the cache
    term = np.empty((rows, n[1], n[2]))
    for r in range(0, n[0], rows):
        slab = out[r:r + rows]
        part = term[:len(slab)]
        slab.fill(np.inf)
        for k in range(b2):
            np.add(g[r:r + rows, :, k, None], d2[None, None, :, k], out=part)
            np.minimum(slab, part, out=slab)
        np.sqrt(slab, out=slab)
    return np.transpose(out, np.argsort(order))


def own_grid(rois: list[Roi], spacing: float | tuple[float, float], where: Path,
             align: Sequence[float] | np.ndarray | None = None
             ) -> tuple[np.ndarray, tuple[int, int, int]]:
    """An axial grid around the ROIs' contours (their own slice step, `spacing` mm in
    plane, or (x, y) mm, `MARGIN_MM` around): its affine and shape. With `align` (a
    voxel centre of an image, mm), the grid's voxel centres lie on that image's in
    plane: the ROI's voxels are the image's where both exist."""
    points = [p for roi in rois for p in roi.contours]
    if not points:
        raise StructureError(f"{where}: error: " + (no_volume_text(rois[0]) if len(rois) == 1
                                                     else "no closed contours in its ROIs"))
    pitch = np.broadcast_to(np.asarray(spacing, np.float64), (2,))
    if not (pitch > 0).all():
        raise StructureError(f"{where}: error: spacing= must be a positive number of mm, not "
                             f"{spacing!r}")
    every = np.concatenate(points)
    planes = np.unique(np.round([float(np.mean(p[:, 2])) for p in points], 4))
    for p in points:
        if np.ptp(p[:, 2]) > 1e-3:
            raise StructureError(f"{where}: error: a contour does not lie in an axial plane; "
                                 f"without the image it was drawn on, a grid of its own is "
                                 f"axial (give the folder with the image)")
    steps = np.diff(planes)
    step = float(steps.min()) if len(planes) > 1 else float(pitch.min())
    if len(planes) > 1 and np.abs(steps / step - np.round(steps / step)).max() > \
            SLICE_TOLERANCE:
        raise StructureError(f"{where}: error: the contours' planes are not on one slice "
                             f"step (steps of {', '.join(f'{d:g}' for d in np.unique(steps))}"
                             f" mm): give the folder with the image they were drawn on")
    lo = every[:, :2].min(axis=0) - MARGIN_MM
    hi = every[:, :2].max(axis=0) + MARGIN_MM
    if align is not None:
        origin = np.asarray(align, np.float64)[:2]
        lo = origin + np.floor((lo - origin) / pitch) * pitch
    extra = int(np.ceil(MARGIN_MM / step))
    z0 = planes[0] - extra * step
    count_z = int(round((planes[-1] - planes[0]) / step)) + 1 + 2 * extra
    count_xy = np.ceil((hi - lo) / pitch).astype(int) + 1
    affine = np.diag([pitch[0], pitch[1], step, 1.0])
    affine[:3, 3] = (lo[0], lo[1], z0)
    return affine, (int(count_xy[0]), int(count_xy[1]), count_z)


@dataclass(frozen=True)
class ContourVolume:
    """An ROI's volume from its contours (`contour_volume`): what a planning system
    reports, and how it was counted."""

    cc: float
    #: the even-odd area of each plane's contours, mm^2, by the plane's position (mm
    #: along the planes' normal)
    areas: dict[float, float]
    #: the thickness each plane's slab stands for, mm
    thickness_mm: float


@dataclass(frozen=True)
class Planes:
    """An ROI's contours on their planes (`contour_planes`): the in-plane axes `u`, `v`
    and the normal `n` (orthonormal, patient mm), each contour's 2D points and plane
    index, the planes' positions along `n`, and the slab thickness each plane stands
    for: what `contour_volume` counts and a DVH samples (`dose_volume.sampling`)."""

    u: np.ndarray
    v: np.ndarray
    n: np.ndarray
    polygons: list[np.ndarray]  # (N, 2): u, v
    plane_of: np.ndarray  # contour -> plane index
    positions: np.ndarray  # plane index -> position along n, mm
    thickness: float


def _newell_normal(points: np.ndarray) -> np.ndarray:
    """A closed polygon's normal times twice its area (Newell's method: exact for a
    planar polygon, whatever its winding or shape)."""
    a = np.asarray(points, np.float64)
    b = np.roll(a, -1, axis=0)
    return np.array([np.sum((a[:, 1] - b[:, 1]) * (a[:, 2] + b[:, 2])),
                     np.sum((a[:, 2] - b[:, 2]) * (a[:, 0] + b[:, 0])),
                     np.sum((a[:, 0] - b[:, 0]) * (a[:, 1] + b[:, 1]))])


def contour_planes(roi: Roi, thickness_mm: float | None = None, where: Path | str = ""
                   ) -> Planes:
    """The ROI's contours on their planes:

    1. the normal: the largest contour's (Newell's), turned so its largest component is
       positive; every contour's must be parallel to it, and every contour planar within
       `PLANAR_TOLERANCE_MM` (else an error naming a point of it);
    2. each contour's position along the normal; positions within `PLANE_TOLERANCE_MM`
       are one plane;
    3. the slab each plane stands for: the smallest step between the ROI's planes, or
       `thickness_mm` (the image's slice step) for an ROI on one plane, which has no
       step of its own (an error without it)."""
    name = roi.name
    if not roi.contours:
        raise StructureError(f"{where}: error: {no_volume_text(roi)}")
    normals = [_newell_normal(p) for p in roi.contours]
    sizes = [float(np.linalg.norm(m)) for m in normals]
    big = int(np.argmax(sizes))
    if not sizes[big] > 0:
        raise StructureError(f"{where}: error: the contours of ROI '{name}' enclose no area")
    n = normals[big] / sizes[big]
    n = n if n[int(np.argmax(np.abs(n)))] > 0 else -n

    def near(points: np.ndarray) -> str:
        return f"near ({', '.join(f'{c:.1f}' for c in points[0])}) mm"

    for points, normal, size in zip(roi.contours, normals, sizes):
        if size > 0 and abs(float(normal @ n)) < 0.999 * size:
            raise StructureError(f"{where}: error: the contours of ROI '{name}' do not lie on "
                                 f"parallel planes (one {near(points)})")
    depth = [np.asarray(points, np.float64) @ n for points in roi.contours]
    for points, w in zip(roi.contours, depth):
        if np.ptp(w) > PLANAR_TOLERANCE_MM:
            raise StructureError(f"{where}: error: a contour of ROI '{name}' is not planar (its "
                                 f"points are {np.ptp(w):.3g} mm apart along the planes' "
                                 f"normal, {near(points)})")
    u = np.eye(3)[0] - n[0] * n if abs(n[0]) < 0.9 else np.eye(3)[1] - n[1] * n
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    position = np.array([float(np.mean(w)) for w in depth])
    order = np.sort(position)
    starts = np.concatenate([[True], np.diff(order) > PLANE_TOLERANCE_MM])
    positions = order[starts]
    plane_of = np.searchsorted(positions, position + PLANE_TOLERANCE_MM, side="right") - 1
    steps = np.diff(positions)
    thickness = float(steps.min()) if len(steps) else thickness_mm
    if thickness is None or not thickness > 0:
        raise StructureError(f"{where}: error: ROI '{name}' lies on one plane: its volume "
                             f"needs the slice step of the image it was drawn on")
    polygons = [np.column_stack([p @ u, p @ v]) for p in roi.contours]
    return Planes(u, v, n, polygons, plane_of.astype(np.int64), positions, float(thickness))


def _inside_polygon(point: np.ndarray, polygon: np.ndarray) -> bool:
    """Whether a 2D point lies inside a closed 2D polygon (the crossing test)."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    spans = (a[:, 1] > point[1]) != (b[:, 1] > point[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        x = a[:, 0] + (point[1] - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.count_nonzero(spans & (point[0] < x)) % 2)


def contour_volume(roi: Roi, thickness_mm: float | None = None,
                   where: Path | str = "") -> ContourVolume:
    """The ROI's volume as planning systems (and dicompyler) report it from the contours:
    its planes and slab (`contour_planes`); each plane's area by the even-odd rule, every
    contour's shoelace area added when it lies inside an even number of the plane's other
    contours (an outline, an island in a hole) and taken away when odd (a hole), a
    contour's depth that of its first point; the volume the areas times the slab.
    Contours that cross each other are counted by those depths, not by the even-odd area
    of their overlap."""
    return planes_volume(contour_planes(roi, thickness_mm, where))


def planes_volume(planes: Planes) -> ContourVolume:
    """`contour_volume` of contours already on their planes."""
    areas = dict.fromkeys(planes.positions.tolist(), 0.0)
    for index, position in enumerate(planes.positions.tolist()):
        polygons = [p for p, k in zip(planes.polygons, planes.plane_of) if k == index]
        for n, polygon in enumerate(polygons):
            a, b = polygon, np.roll(polygon, -1, axis=0)
            area = abs(0.5 * float(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1])))
            depth = sum(_inside_polygon(polygon[0], other)
                        for m, other in enumerate(polygons) if m != n)
            areas[position] += -area if depth % 2 else area
    return ContourVolume(sum(areas.values()) * planes.thickness / 1000.0, areas,
                         planes.thickness)


def volume_cc(mask: np.ndarray, affine: np.ndarray) -> float:
    """The mask's volume in cubic centimetres."""
    voxel = abs(float(np.linalg.det(affine[:3, :3])))
    return float(mask.sum()) * voxel / 1000.0


def contour_volume_cc(roi: Roi, thickness_mm: float | None = None,
                      where: Path | str = "") -> float:
    """`contour_volume(...).cc`: the ROI's volume in cc from its contours."""
    return contour_volume(roi, thickness_mm, where).cc
