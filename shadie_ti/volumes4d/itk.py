"""MetaImage (`.mha`, `.mhd`) and NRRD (`.nrrd`, `.nhdr`) volumes, 3D or 4D, through
SimpleITK.

Steps of `ItkReader.read` (`read_image` runs them on a SimpleITK image in memory):
1. read the header only (`ImageFileReader.ReadImageInformation`) and check it: one
   scalar component, 3 or 4 axes once trailing axes of size 1 are dropped;
2. `check_memory` with the final shape, before any pixel is read;
3. read the pixels and transpose SimpleITK's [t, z, y, x] array to (F, X, Y, Z);
4. the affine: SimpleITK's origin, spacing and direction are already DICOM LPS, so
   affine[:3, :3] = direction @ diag(spacing) and affine[:3, 3] = origin; a 4D image's
   4th spacing is the frame interval.

`.nii` is left to the NIfTI reader (nibabel), although SimpleITK could read it too.
May import SimpleITK and NumPy; knows nothing of shaders or Taichi.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from .dataset import DataError, Dataset, Options, check_memory, check_not_empty
from .files import first_bytes
from .stream import FrameSource, Slices, array_source, read_whole, slab_length

FORMAT_OF_SUFFIX = {".mha": "MetaImage", ".mhd": "MetaImage", ".nrrd": "NRRD", ".nhdr": "NRRD"}
DETACHED = (".mhd", ".nhdr")  # headers whose voxels are in another file
# a 4D direction may carry rounding in its time row and column; more is a real mix
TIME_AXIS_TOLERANCE = 1e-6


class ItkReader:
    """MetaImage and NRRD files, read by SimpleITK."""

    name = "MetaImage/NRRD"
    suffixes = tuple(FORMAT_OF_SUFFIX)

    def sniff(self, path: Path) -> bool:
        return path.is_file() and path.suffix.lower() in FORMAT_OF_SUFFIX

    def read(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        return read_whole(self.open(path, options))

    def open(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        import SimpleITK as sitk

        file_reader = sitk.ImageFileReader()
        file_reader.SetFileName(str(path))
        try:
            file_reader.ReadImageInformation()
        except RuntimeError as err:
            raise DataError(f"{path}: error: not a readable image ({_itk_reason(err)})") from None

        size, direction, spacing, origin = _checked_header(
            file_reader, file_reader.GetNumberOfComponents(), path, options)
        if _streams(path):
            return _streamed_file(file_reader, size, direction, spacing, origin, path)
        try:
            image = file_reader.Execute()
        except RuntimeError as err:
            # a detached header (.mhd, .nhdr) names a data file that may be missing
            what = ("its data file missing or truncated" if path.suffix.lower() in DETACHED
                    else "the file truncated")
            raise DataError(f"{path}: error: cannot read the image data, is {what}? "
                            f"({_itk_reason(err)})") from None
        return _dataset(image, size, direction, spacing, origin,
                        f"{FORMAT_OF_SUFFIX[path.suffix.lower()]} {path}")


def read_image(image, where: str, options: Options) -> tuple[Dataset, np.dtype]:
    """Steps 1-4 on a SimpleITK image in memory, as `ItkReader.read` reads a file;
    `where` names it in messages."""
    size, direction, spacing, origin = _checked_header(
        image, image.GetNumberOfComponentsPerPixel(), where, options)
    return _dataset(image, size, direction, spacing, origin, f"SimpleITK image {where}")


def _checked_header(info, components: int, path: str | Path, options: Options):
    """Steps 1-2 on what `info` (a file reader after ReadImageInformation, or an image)
    says: its size, and its direction, spacing and origin as arrays."""
    import SimpleITK as sitk

    pixel_type = sitk.GetPixelIDValueAsString(info.GetPixelID())
    if "complex" in pixel_type:
        raise DataError(f"{path}: error: an image of {pixel_type} values; a volume needs "
                        f"real values")
    if components != 1:
        raise DataError(f"{path}: error: an image of {components} components per voxel "
                        f"(a vector or colour image); a volume needs one value per voxel")
    size = tuple(info.GetSize())
    check_not_empty(path, size)
    ndim = _volume_ndim(size)
    if ndim not in (3, 4):
        raise DataError(f"{path}: error: a {len(size)}D image ({_shape_text(size)}); a "
                        f"volume has 3 axes, a 4D dataset 4")
    grid = size[:3]
    shape = grid if ndim == 3 else (size[3],) + grid
    check_memory(path, shape, options.dtype)

    d = info.GetDimension()
    direction = np.array(info.GetDirection(), dtype=np.float64).reshape(d, d)
    spacing = np.array(info.GetSpacing(), dtype=np.float64)
    origin = np.array(info.GetOrigin(), dtype=np.float64)
    if ndim == 4 and (np.abs(direction[3, :3]).max() > TIME_AXIS_TOLERANCE
                      or np.abs(direction[:3, 3]).max() > TIME_AXIS_TOLERANCE):
        raise DataError(f"{path}: error: the direction matrix mixes the 4th (time) axis "
                        f"with the spatial axes")
    return size, direction, spacing, origin


def _dataset(image, size: tuple[int, ...], direction: np.ndarray, spacing: np.ndarray,
             origin: np.ndarray, described: str) -> tuple[Dataset, np.dtype]:
    """Steps 3-4: the image's pixels and geometry as a Dataset, and the stored dtype."""
    import SimpleITK as sitk

    ndim = _volume_ndim(size)
    grid = size[:3]
    stored = sitk.GetArrayViewFromImage(image)  # [.., t, z, y, x], no copy
    stored_dtype = stored.dtype
    # drop the trailing axes of size 1 (leading in NumPy order), then reverse the rest
    stored = stored.reshape(stored.shape[len(size) - ndim:])
    order = (2, 1, 0) if ndim == 3 else (0, 3, 2, 1)
    # streamed from the image a slab at a time (the view keeps it alive): every block is
    # a copy, so the values never share memory with the image (a caller's, in memory)
    values = array_source(stored.transpose(order), described)
    read_blocks = values.blocks

    def blocks(frame: int, _image=image):  # the view needs its image alive while read
        return read_blocks(frame)

    values = replace(values, blocks=blocks)
    return _geometry(values, ndim, grid, direction, spacing, origin, described), stored_dtype


def _geometry(values, ndim: int, grid: tuple[int, ...], direction: np.ndarray,
              spacing: np.ndarray, origin: np.ndarray, described: str) -> Dataset:
    """Step 4: the Dataset of `values` (an array source) with the image's geometry."""

    affine = np.eye(4)
    affine[:3, :3] = direction[:3, :3] @ np.diag(spacing[:3])
    affine[:3, 3] = origin[:3]
    frames = values.shape[0] if ndim == 4 else 0
    frame_times = (tuple(float(t * spacing[3]) for t in range(frames)) if frames else None)
    counted = f", {frames} frames" if frames else ""
    source = f"{described} ({_shape_text(grid)}{counted})"
    return Dataset(values=values, dims=3, frames=frames,
                   spacing=tuple(float(s) for s in np.linalg.norm(affine[:3, :3], axis=0)),
                   affine=affine, frame_times=frame_times, source=source)


def _streams(path: Path) -> bool:
    """Whether SimpleITK reads a region of the file without reading the rest: raw
    (uncompressed) MetaImage and NRRD data. A compressed file is inflated from its start
    for every region, so it is read whole instead (its stored type, not float32)."""
    first = first_bytes(path, 8192)
    if first is None:
        return False
    text = first.decode("latin-1").lower()
    if path.suffix.lower() in (".mha", ".mhd"):
        return "compresseddata = true" not in text and "compresseddata=true" not in text
    encoding = next((line.split(":", 1)[1].strip() for line in text.splitlines()
                     if line.startswith("encoding:")), "raw")
    return encoding == "raw"


def _streamed_file(file_reader, size: tuple[int, ...], direction: np.ndarray,
                   spacing: np.ndarray, origin: np.ndarray, path: Path
                   ) -> tuple[Dataset, np.dtype]:
    """Steps 3-4 for a raw file: each block a region of slices SimpleITK reads alone."""
    import SimpleITK as sitk

    ndim = _volume_ndim(size)
    grid = tuple(size[:3])
    extra = [0] * (len(size) - ndim)  # trailing axes of size 1: collapsed
    step = slab_length(grid[0] * grid[1], grid[2])
    what = ("its data file missing or truncated" if path.suffix.lower() in DETACHED
            else "the file truncated")
    stored_dtype = np.dtype(sitk.GetArrayViewFromImage(sitk.Image(
        [1] * 3, file_reader.GetPixelID())).dtype)

    def blocks(frame: int):
        for start in range(0, grid[2], step):
            n = min(step, grid[2] - start)
            file_reader.SetExtractIndex([0, 0, start] + ([frame] if ndim == 4 else []) + extra)
            file_reader.SetExtractSize([grid[0], grid[1], n] + ([0] if ndim == 4 else [])
                                       + extra)
            try:
                region = file_reader.Execute()
            except RuntimeError as err:
                raise DataError(f"{path}: error: cannot read the image data, is {what}? "
                                f"({_itk_reason(err)})") from None
            slab = sitk.GetArrayViewFromImage(region).reshape(n, grid[1], grid[0])
            if whole:  # integer pixels go on as they lie, x fastest (`stream.Slices`)
                yield 2, start, Slices(np.array(slab), np.ones(n, np.float32),
                                       np.zeros(n, np.float32))
            else:
                yield 2, start, slab.transpose(2, 1, 0).astype(np.float32)

    whole = stored_dtype.kind in "iu" and stored_dtype.itemsize <= 4
    shape = grid if ndim == 3 else (size[3],) + grid
    values = FrameSource(shape, blocks, str(path), stored=stored_dtype,
                         order="F" if whole else "C")
    described = f"{FORMAT_OF_SUFFIX[path.suffix.lower()]} {path}"
    return _geometry(values, ndim, grid, direction, spacing, origin, described), stored_dtype


def _volume_ndim(size: tuple[int, ...]) -> int:
    """The number of axes once trailing axes of size 1 beyond the third are dropped."""
    ndim = len(size)
    while ndim > 3 and size[ndim - 1] == 1:
        ndim -= 1
    return ndim


def _shape_text(shape: tuple[int, ...]) -> str:
    return "x".join(str(n) for n in shape)


def _itk_reason(err: RuntimeError) -> str:
    """SimpleITK's several-line message as one short clause, without source locations."""
    import re

    lines = [line.strip() for line in str(err).splitlines()]
    # "Reason:" is the C library's last errno, often stale ("No such file" for a short file)
    lines = [line for line in lines
             if line and not line.startswith(("Exception thrown in", "Reason:"))]
    text = "; ".join(lines) or "unknown SimpleITK error"
    text = re.sub(r"(ITK ERROR|sitk::ERROR):\s*", "", text)
    return re.sub(r"\w+\(0x[0-9a-fA-F]+\):\s*", "", text)
