"""The readers of single files that need no library of their own (NumPy, images), the
`Reader` protocol every reader follows, and `as_declared`, which checks what any reader
read against the declared kind and applies the options.

The ordered list of readers and the dispatch by `sniff` are in `registry.py`: no reader
imports the registry, so each reader module imports alone.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Protocol

import numpy as np

from .dataset import (
    DataError,
    Dataset,
    Options,
    apply_value_options,
    check_memory,
    check_not_empty,
    finite_values,
    with_warnings,
)
from .stream import array_source, materialize, npy_file_source, read_whole

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


class Reader(Protocol):
    """What the registry asks of a reader. `name` and `suffixes` are read-only here, so
    a class attribute such as `suffixes = (".npy", ".npz")` satisfies the protocol."""

    @property
    def name(self) -> str: ...

    @property
    def suffixes(self) -> tuple[str, ...]: ...

    def sniff(self, path: Path) -> bool:
        """Cheaply: is `path` this reader's (a suffix, a magic number, a folder's files)?"""

    def read(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        """The dataset as stored (values float32) and the stored dtype."""

    def open(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        """As `read`, with a volume's values left to be read as they stream (a
        `stream.FrameSource`): only the header is read here, and checked."""


class NpyReader:
    """`.npy` arrays (and `.npz` holding one array): no geometry, unit spacing."""

    name = "NumPy"
    suffixes = (".npy", ".npz")

    def sniff(self, path: Path) -> bool:
        return path.is_file() and path.suffix.lower() in self.suffixes

    def read(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        return read_whole(self.open(path, options))

    def open(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        import zipfile

        # an empty or cut file is an EOFError, a cut .npz member a BadZipFile
        unreadable = (OSError, ValueError, EOFError, zipfile.BadZipFile)
        try:
            streamed = npy_file_source(path)
            if streamed is not None:
                check_not_empty(path, streamed.shape)
                check_memory(path, streamed.shape, options.dtype)
                return Dataset(values=streamed, dims=3, source=f"NumPy array {path}"), \
                    streamed.stored
            loaded = np.load(path, allow_pickle=False,
                             mmap_mode="r" if path.suffix.lower() == ".npy" else None)
            if isinstance(loaded, np.lib.npyio.NpzFile):
                names = list(loaded.keys())
                if len(names) != 1:
                    raise DataError(f"{path}: error: a .npz must hold one array, this one "
                                    f"holds {len(names)} ({', '.join(names)})")
                loaded = loaded[names[0]]
        except unreadable as err:
            reason = str(err).strip().splitlines()[0] if str(err).strip() else \
                f"{type(err).__name__}: the file is empty or cut short"
            if "Python objects" in reason or "allow_pickle" in reason:
                reason = ("it holds Python objects, as NumPy saves a list of arrays of "
                          "different shapes; a dataset is one array of numbers")
            raise DataError(f"{path}: error: not a readable NumPy file ({reason})") from None
        return array_dataset(np.asarray(loaded), path, options, f"NumPy array {path}")


def array_dataset(array: np.ndarray, where: str | Path, options: Options, source: str
                  ) -> tuple[Dataset, np.dtype]:
    """An array as a `.npy` file gives it: float32 values, no geometry, and the stored
    dtype. 4D data is (frames, X, Y, Z): the frame axis first."""
    if not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
        raise DataError(f"{where}: error: array of {array.dtype} is not numeric")
    check_not_empty(where, array.shape)
    check_memory(where, array.shape, options.dtype)
    # a volume streams a slab at a time where it is kept (`stream.py`), never copied whole
    values = array_source(array, where) if array.ndim in (3, 4) else array.astype(np.float32)
    return Dataset(values=values, dims=min(array.ndim, 3), source=source), array.dtype


class ImageReader:
    """PNG/JPEG images: 1xN tables (transfer functions, colormaps) and 2D images."""

    name = "image"
    suffixes = IMAGE_SUFFIXES

    def sniff(self, path: Path) -> bool:
        return path.is_file() and path.suffix.lower() in self.suffixes

    def read(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        from PIL import Image, UnidentifiedImageError

        try:
            with Image.open(path) as image:
                image.load()
                rgba = np.asarray(image.convert("RGBA"))
                grey = np.asarray(image.convert("F")) if image.mode not in ("RGBA", "RGB") \
                    else None
                mode = image.mode
        except (OSError, UnidentifiedImageError) as err:
            raise DataError(f"{path}: error: not a readable image ({err})") from None
        dataset = Dataset(values=rgba.astype(np.float32), dims=2,
                          source=f"{mode} image {path} ({rgba.shape[1]}x{rgba.shape[0]})",
                          metadata={"grey": grey, "image": True})
        return dataset, np.dtype(np.uint8)

    open = read  # an image is small: read whole


def as_declared(dataset: Dataset, stored: np.dtype, kind: str, options: Options,
                where: str | Path) -> Dataset:
    """What a reader read (or `memory.read_object` converted), checked against the
    declared `kind`, with the value options applied."""
    check_not_empty(where, dataset.values.shape)
    if kind not in ("data3d", "data4d"):  # tables are small: read whole, as they were
        dataset = materialize(dataset)
    dataset = _as_kind(dataset, kind, where)
    if kind.endswith("_rgba"):
        # colours stay in [0, 1]; scale and units do not apply; NaN is transparent black
        values, warning = finite_values(dataset.values, 0.0, where)
        return with_warnings(replace(dataset, values=values), warning) if warning else dataset
    return apply_value_options(dataset, options, stored, where)


def _as_kind(dataset: Dataset, kind: str, path: str | Path) -> Dataset:
    """Reshape what was read into what the declaration wants, or say why it cannot."""
    values = dataset.values
    if dataset.metadata.get("image"):
        rgba = values / np.float32(255.0)  # (rows, cols, 4) in [0, 1]
        grey = dataset.metadata.get("grey")
        if grey is None:
            grey = values[..., :3] @ np.array([0.299, 0.587, 0.114], np.float32)
        if kind in ("data1d", "data1d_rgba"):
            if 1 not in values.shape[:2]:
                raise DataError(f"{path}: error: {kind} needs a 1xN (or Nx1) image, this one is "
                                f"{values.shape[1]}x{values.shape[0]}")
            table = rgba.reshape(-1, 4) if kind == "data1d_rgba" else grey.reshape(-1)
            return replace(dataset, values=np.ascontiguousarray(table), dims=1,
                           rgba=kind == "data1d_rgba")
        if kind in ("data2d", "data2d_rgba"):
            # (u, v): u along the columns, v along the rows from the top
            table = rgba.transpose(1, 0, 2) if kind == "data2d_rgba" else grey.T
            return replace(dataset, values=np.ascontiguousarray(table), dims=2,
                           rgba=kind == "data2d_rgba")
        raise DataError(f"{path}: error: an image can be data1d, data2d or their _rgba forms, "
                        f"not {kind}")
    want = {"data1d": 1, "data2d": 2, "data3d": 3, "data4d": 4}
    if kind in ("data1d_rgba", "data2d_rgba"):
        dims = 1 if kind == "data1d_rgba" else 2
        if values.ndim != dims + 1 or values.shape[-1] != 4:
            raise DataError(f"{path}: error: {kind} needs an array of shape "
                            f"({'N' if dims == 1 else 'U, V'}, 4), this one is {values.shape}")
        return replace(dataset, dims=dims, rgba=True)
    ndim = want[kind]
    if kind == "data3d" and dataset.frames:
        raise DataError(f"{path}: error: this holds {dataset.frames} frames of "
                        f"{'x'.join(map(str, dataset.grid_shape))}: declare it data4d")
    if kind == "data4d" and values.ndim == 3:
        raise DataError(f"{path}: error: this is one 3D volume "
                        f"({'x'.join(map(str, values.shape))}): declare it data3d")
    if values.ndim != ndim:
        raise DataError(f"{path}: error: {kind} needs a {ndim}D array, this one has shape "
                        f"{values.shape}")
    if kind == "data4d":
        if values.shape[0] < 1:
            raise DataError(f"{path}: error: a 4D dataset needs at least one frame")
        return replace(dataset, dims=3, frames=values.shape[0])
    return replace(dataset, dims=ndim)
