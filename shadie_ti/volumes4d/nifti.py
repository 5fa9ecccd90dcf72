"""NIfTI-1 and NIfTI-2 volumes (`.nii`, `.nii.gz`, and `.hdr`/`.img` pairs, Analyze 7.5
included), 3D or 4D, through nibabel.

Steps of `NiftiReader.read` (`read_image` runs 1-5 on an image already loaded, or
made in memory):
1. `nibabel.load`, which reads the header only; check it: real scalar voxels, 3 or 4
   axes once trailing axes of size 1 are dropped;
2. `check_memory` with the final shape, before any voxel is read;
3. the voxels are read when they stream (`stream.py`), a slab of k-slices at a time in
   file order; nibabel's array proxy applies scl_slope and scl_inter, and takes a slope
   of 0 or NaN as no scaling, as the NIfTI standard says;
4. the affine: nibabel's `img.affine`, which is the sform when sform_code > 0, else the
   qform when qform_code > 0, else (Analyze files) nibabel's fallback from pixdim alone
   (x flipped, centred on the grid: no real geometry), converted from NIfTI's RAS+ to
   DICOM LPS by diag(-1, -1, 1, 1); both codes 0: SimpleITK's reading, pixdim along
   the LPS axes from (0, 0, 0), with a warning; then from metres or micrometres to
   millimetres when xyzt_units says so;
5. frame times of a 4D file: t * pixdim[4], in seconds (xyzt_units ms and us
   converted); none when the 4th axis is not time (Hz, ppm, rad/s) or pixdim[4] <= 0.

May import nibabel and NumPy; knows nothing of shaders or Taichi.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from .dataset import DataError, Dataset, Options, check_memory, check_not_empty
from .files import first_bytes
from .stream import FrameSource, read_whole, slab_length

RAS_TO_LPS = np.diag([-1.0, -1.0, 1.0, 1.0])
MM_PER_SPACE_UNIT = {"mm": 1.0, "meter": 1000.0, "micron": 0.001, "unknown": 1.0}
SECONDS_PER_TIME_UNIT = {"sec": 1.0, "msec": 1e-3, "usec": 1e-6, "unknown": 1.0}
# sizeof_hdr, the first int32 of an Analyze / NIfTI-1 (348) or NIfTI-2 (540) header
HEADER_SIZES = (348, 540)


class NiftiReader:
    """NIfTI files (and Analyze-style pairs), read by nibabel."""

    name = "NIfTI"
    suffixes = (".nii", ".nii.gz", ".hdr", ".img")

    def sniff(self, path: Path) -> bool:
        if not path.is_file():
            return False
        name = path.name.lower()
        if name.endswith((".nii", ".nii.gz")):
            return True
        # .hdr and .img are common names elsewhere too: ask for the header's size field
        if name.endswith(".hdr"):
            return _has_analyze_header(path)
        if name.endswith(".img"):
            return _has_analyze_header(path.with_suffix(".hdr")) or \
                _has_analyze_header(path.with_suffix(".HDR"))
        return False

    def read(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        return read_whole(self.open(path, options))

    def open(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        import nibabel as nib
        from nibabel.filebasedimages import ImageFileError
        from nibabel.spatialimages import HeaderDataError

        unreadable = (ImageFileError, HeaderDataError, OSError, EOFError, ValueError,
                      zlib.error)
        _check_header_size(path)
        try:
            # keep the (gzip) file open between slabs: reopening would decompress from the
            # start for each one
            image = nib.load(path, keep_file_open=True)
        except unreadable as err:
            raise DataError(f"{path}: error: not a readable NIfTI file ({_one_line(err)})"
                            ) from None
        return read_image(image, path, options)


def read_image(image, path: str | Path, options: Options, described: str | None = None
               ) -> tuple[Dataset, np.dtype]:
    """Steps 1-5 on a nibabel image: one opened from a file, or made in memory (whose
    `dataobj` is an array, unscaled: nibabel's values for it). `path` names it in
    messages; `described` replaces it in the dataset's `source`."""
    import nibabel as nib
    from nibabel.filebasedimages import ImageFileError
    from nibabel.spatialimages import HeaderDataError

    unreadable = (ImageFileError, HeaderDataError, OSError, EOFError, ValueError, zlib.error)
    if not isinstance(image, nib.analyze.AnalyzeImage):
        raise DataError(f"{path}: error: not a NIfTI or Analyze image (nibabel read it "
                        f"as {type(image).__name__})")
    header = image.header
    stored_dtype = image.get_data_dtype()
    if stored_dtype.fields is not None or not (np.issubdtype(stored_dtype, np.integer)
                                               or np.issubdtype(stored_dtype, np.floating)):
        raise DataError(f"{path}: error: voxels of type {_describe_dtype(stored_dtype)}; a "
                        f"volume needs one real value per voxel")
    size = tuple(int(n) for n in image.shape)
    check_not_empty(path, size)
    ndim = len(size)
    while ndim > 3 and size[ndim - 1] == 1:
        ndim -= 1
    if ndim not in (3, 4):
        raise DataError(f"{path}: error: a {len(size)}D image ({_shape_text(size)}); a "
                        f"volume has 3 axes, a 4D dataset 4 (more is a vector or "
                        f"multi-component image)")
    grid = size[:3]
    frames = size[3] if ndim == 4 else 0
    shape = (frames,) + grid if frames else grid
    check_memory(path, shape, options.dtype)

    trailing = (0,) * (len(size) - ndim)  # the dropped axes of size 1
    proxy = image.dataobj
    step = slab_length(grid[0] * grid[1], grid[2])

    def blocks(frame: int):
        # k-slabs, in the order they lie in the file (a .nii.gz is read forwards once)
        for start in range(0, grid[2], step):
            index: tuple = (slice(None),) * 2 + (slice(start, start + step),)
            index += ((frame,) if frames else ()) + trailing
            try:
                slab = np.asarray(proxy[index], dtype=np.float32)
            except unreadable as err:
                raise DataError(f"{path}: error: cannot read the voxel data, is the file "
                                f"truncated? ({_one_line(err)})") from None
            yield 2, start, slab

    values = FrameSource(shape, blocks, str(path), stored=np.dtype(stored_dtype))

    space_unit, time_unit = _units(header)
    affine, warnings = _patient_affine(image, path)
    affine[:3, :] *= MM_PER_SPACE_UNIT.get(space_unit, 1.0)
    affine[3] = (0.0, 0.0, 0.0, 1.0)
    frame_times = None
    if frames:
        dt = float(header.get_zooms()[3]) if len(header.get_zooms()) > 3 else 0.0
        if time_unit in SECONDS_PER_TIME_UNIT and np.isfinite(dt) and dt > 0:
            dt *= SECONDS_PER_TIME_UNIT[time_unit]
            frame_times = tuple(float(t * dt) for t in range(frames))

    kind = _format_name(image)
    counted = f", {frames} frames" if frames else ""
    slope, inter = getattr(proxy, "slope", 1.0), getattr(proxy, "inter", 0.0)
    dataset = Dataset(
        values=values, dims=3, frames=frames,
        spacing=tuple(float(s) for s in np.linalg.norm(affine[:3, :3], axis=0)),
        affine=affine, frame_times=frame_times,
        source=f"{kind} {described or path} ({_shape_text(grid)}{counted})",
        metadata={"affine_from": _affine_origin(header), "scl_slope": float(slope),
                  "scl_inter": float(inter), **({"warnings": warnings} if warnings else {})})
    return dataset, stored_dtype


def _patient_affine(image, path: str | Path) -> tuple[np.ndarray, list[str]]:
    """Step 4 before units: nibabel's affine in LPS, or for a NIfTI whose sform and qform
    codes are both 0 (no orientation) SimpleITK's reading of it, with a warning: the
    pixdim spacing along the patient axes from (0, 0, 0), which is the standard's
    "method 1" grid without the turn to LPS (nibabel's fallback flips x and centres the
    grid, so the two would disagree by a flip and a shift)."""
    header = image.header
    try:
        codes = int(header["sform_code"]), int(header["qform_code"])
    except (KeyError, ValueError):  # Analyze 7.5: no codes, nibabel's fallback
        return RAS_TO_LPS @ np.asarray(image.affine, dtype=np.float64), []
    if codes != (0, 0):
        return RAS_TO_LPS @ np.asarray(image.affine, dtype=np.float64), []
    zooms = [float(z) for z in header.get_zooms()[:3]]
    affine = np.diag([*zooms, 1.0])
    return affine, [f"{path}: warning: sform and qform codes are 0 (no orientation): "
                    f"{' x '.join(f'{z:g}' for z in zooms)} mm voxels along the patient "
                    f"axes from (0, 0, 0), as SimpleITK does"]


def _check_header_size(path: Path) -> None:
    """A `.nii` or `.nii.gz` whose sizeof_hdr is neither 348 nor 540 is a broken header:
    nibabel would mend it with a log line and read on, SimpleITK refuses it. A file too
    short or not gzip is left to nibabel, whose message says so."""
    import gzip

    if not path.name.lower().endswith((".nii", ".nii.gz")):
        return  # .hdr: `sniff` checked its sizeof_hdr already
    try:
        opener = gzip.open if path.name.lower().endswith(".gz") else open
        with opener(path, "rb") as f:
            head = f.read(4)
    except (OSError, EOFError, zlib.error):
        return
    sizes = {int.from_bytes(head, "little"), int.from_bytes(head, "big")}
    if len(head) == 4 and not sizes & set(HEADER_SIZES):
        raise DataError(f"{path}: error: not a readable NIfTI file (its sizeof_hdr is "
                        f"{int.from_bytes(head, 'little')}, not 348 or 540: a broken header)")


def _has_analyze_header(path: Path) -> bool:
    first = first_bytes(path, 4)
    return first is not None and len(first) == 4 and (
        int.from_bytes(first, "little") in HEADER_SIZES
        or int.from_bytes(first, "big") in HEADER_SIZES)


def _units(header) -> tuple[str, str]:
    try:
        return header.get_xyzt_units()
    except AttributeError:  # Analyze 7.5 has no unit field: millimetres
        return "mm", "unknown"
    except KeyError:  # a code the standard does not define: as if unknown
        return "unknown", "unknown"


def _affine_origin(header) -> str:
    """Which of the header's transforms nibabel's `affine` is (its `get_best_affine`)."""
    try:
        sform_code, qform_code = int(header["sform_code"]), int(header["qform_code"])
    except (KeyError, ValueError):
        return "pixdim (Analyze: no orientation)"
    if sform_code != 0:
        return f"sform (code {sform_code})"
    if qform_code != 0:
        return f"qform (code {qform_code})"
    return "pixdim (sform and qform codes 0: no orientation)"


def _format_name(image) -> str:
    import nibabel as nib

    for cls, name in ((nib.Nifti2Image, "NIfTI-2"), (nib.Nifti2Pair, "NIfTI-2 pair"),
                      (nib.Nifti1Image, "NIfTI-1"), (nib.Nifti1Pair, "NIfTI-1 pair")):
        if isinstance(image, cls):
            return name
    return "Analyze 7.5"


def _describe_dtype(dtype: np.dtype) -> str:
    if dtype.fields is not None:
        return "RGB" if len(dtype.fields) == 3 else f"{len(dtype.fields)}-component records"
    return str(dtype)


def _shape_text(shape: tuple[int, ...]) -> str:
    return "x".join(str(n) for n in shape)


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__
