"""A folder of 3D frames as one 4D dataset: `thorax_4dct/phase1.nii.gz ... phase10.nii.gz`,
or a folder per phase: `4dct/phase_00/ ... phase_90/`, each a DICOM series.

Steps of `FrameFolderReader.read`:
1. list the folder: hidden entries (`.DS_Store`, `._f1.mha`) are skipped, a file or a
   subfolder is a frame when one of the frame readers claims it (`.npy`, `.mha`,
   `.nii.gz`, a DICOM series folder, ...: the registry hands them over, less images,
   which are not volumes), anything else (README, .txt, .json) is ignored; the `.img`
   of an Analyze `.hdr`/`.img` pair is part of its `.hdr` frame;
2. read the first frame's header, check the memory for all of them, then the others'
   headers; the voxels are read as they stream (`stream.py`), frame f from entry f;
3. order the frames (`phases.order`): by a standard phase attribute their DICOM headers
   all have, else by a percentage in their SeriesDescriptions, else naturally by name
   (`f2` before `f10`, `phase_2` before `phase_10`);
4. check that every frame lies on the first frame's grid: the same shape, and an
   affine whose grid corners are within GRID_TOLERANCE_VOXELS of the first's.

A folder holding DICOM files is not claimed (`sniff` is False), so the DICOM folder
reader, asked earlier, reads it. Imports no registry (`registry.py` makes this reader
with its frame readers), and knows nothing of shaders or Taichi.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from .dataset import DataError, Dataset, Options, check_memory, progress, warnings_of
from .dicom_slices import has_preamble
from .phases import Phase, natural_key, order
from .readers import Reader
from .stream import FrameSource, array_source, read_whole

# frames written by different tools round the geometry differently: a hundredth of a
# voxel is far below anything a rendering shows, a real misregistration is far above it
GRID_TOLERANCE_VOXELS = 0.01


class FrameFolderReader:
    """A folder of 3D volume files, one per frame, as a 4D dataset."""

    name = "frame folder"
    suffixes: tuple[str, ...] = ()  # a folder is found by its own name

    def __init__(self, frame_readers: Sequence[Reader]):
        #: the readers asked, in order, whether a file of the folder is a frame
        self.frame_readers = tuple(frame_readers)

    def sniff(self, path: Path) -> bool:
        # any other folder is claimed, so that a folder without frames gets read's clear
        # error ("no volume files in ...") rather than "no reader for this file"
        return path.is_dir() and not any(_is_dicom(f) for f in _visible_files(path))

    def read(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        return read_whole(self.open(path, options))

    def open(self, path: Path, options: Options) -> tuple[Dataset, np.dtype]:
        frames = self.frame_files(path)
        if not frames:
            ignored = [f.name for f in _visible_entries(path)]
            listed = (f" (ignored: {', '.join(ignored[:5])}{', ...' if len(ignored) > 5 else ''})"
                      if ignored else " (it is empty)")
            raise DataError(f"{path}: error: no volume files in this folder; a 4D folder holds "
                            f"one 3D file (.npy, .mha, .nii.gz, ...) or DICOM series folder "
                            f"per frame{listed}")
        options = replace(options, kind="data3d")  # each frame is one volume
        (first_file, first_reader), rest = frames[0], frames[1:]
        first, first_dtype = first_reader.open(first_file, options)
        _check_is_volume(first_file, first)
        shape = first.values.shape
        check_memory(path, (len(frames),) + shape, options.dtype)
        # headers now, voxels as they stream: frame f's blocks are its file's
        sources = [_as_source(first.values, first_file)]
        read = [first]
        warnings = warnings_of(first)  # each frame's, naming its file
        for file, reader in progress(rest, len(rest), f"reading {path.name}"):
            frame, dtype = reader.open(file, options)
            read.append(frame)
            _check_is_volume(file, frame)
            if frame.values.shape != shape:
                raise DataError(f"{file}: error: frame {file.name} is "
                                f"{_shape_text(frame.values.shape)} but the first frame "
                                f"{first_file.name} is {_shape_text(shape)}; every frame of a "
                                f"4D folder must have the same grid")
            _check_same_grid(file, frame, first, first_file.name)
            if dtype != first_dtype and options.units == "normalized":
                raise DataError(f"{file}: error: frame {file.name} stores {dtype} but the first "
                                f"frame {first_file.name} stores {first_dtype}; "
                                f"units='normalized' needs one stored type")
            sources.append(_as_source(frame.values, file))
            warnings += warnings_of(frame)
        count = len(frames)
        ranked, key, keyed = order([_phase(f, d) for (f, _), d in zip(frames, read)])
        sources = [sources[i] for i in ranked]
        values = FrameSource((count,) + shape, lambda f: sources[f].blocks(0), str(path),
                             stored=np.dtype(first_dtype),
                             order="F" if all(s.order == "F" for s in sources) else "C")
        names = [frames[i][0].name for i in ranked]
        metadata: dict[str, object] = {"frame_files": names,
                    **({"warnings": _merged(warnings)} if warnings else {})}
        if any(d.metadata.get("modality") for d in read):  # DICOM phases: what ordered them
            metadata["phases"] = [{"label": name, "key": key, "value": value}
                                  for name, value in zip(names, keyed)]
        dataset = Dataset(values=values, dims=3, frames=count, spacing=first.spacing,
                          affine=first.affine, units=first.units,
                          source=f"Frame folder {path} ({_shape_text(shape)}, {count} frames "
                                 f"of {first_reader.name})", metadata=metadata)
        return dataset, first_dtype

    def frame_files(self, path: Path) -> list[tuple[Path, Reader]]:
        """The frames of folder `path` (files or subfolders), in natural order, each with
        the reader for it."""
        files = sorted(_visible_entries(path), key=lambda f: natural_key(f.name))
        names = {f.name.lower() for f in files}
        frames: list[tuple[Path, Reader]] = []
        for file in files:
            lower = file.name.lower()
            if lower.endswith(".img") and lower[:-4] + ".hdr" in names:
                continue  # the data half of an Analyze pair: read through its .hdr
            reader = next((r for r in self.frame_readers if r.sniff(file)), None)
            if reader is not None:
                frames.append((file, reader))
        return frames


def _as_source(values, file: Path) -> FrameSource:
    """A frame's values as a source (a reader that read them whole gave an array)."""
    return values if isinstance(values, FrameSource) else array_source(values, file)


def _merged(warnings: list[str]) -> list[str]:
    """The frames' warnings, one line for those that say the same of several frames (the
    first frame's, with how many more)."""
    alike: dict[str, list[str]] = {}
    for text in warnings:
        alike.setdefault(text.split(": warning: ", 1)[-1], []).append(text)
    return [same[0] + (f" (and {len(same) - 1} more frame{'s' if len(same) > 2 else ''})"
                       if len(same) > 1 else "") for same in alike.values()]


def _visible_entries(folder: Path) -> list[Path]:
    try:
        entries = list(folder.iterdir())
    except OSError as err:
        raise DataError(f"{folder}: error: cannot list this folder ({err.strerror})") from None
    return [f for f in entries if not f.name.startswith(".") and (f.is_file() or f.is_dir())]


def _visible_files(folder: Path) -> list[Path]:
    return [f for f in _visible_entries(folder) if f.is_file()]


def _phase(entry: Path, frame: Dataset) -> Phase:
    """What orders a frame among the others (`phases.order`)."""
    return Phase(name=entry.name, description=frame.metadata.get("series_description", ""),
                 attributes=frame.metadata.get("phase", {}))


def _is_dicom(file: Path) -> bool:
    """A DICOM file: the `.dcm` suffix, or `DICM` after the 128-byte preamble."""
    return file.suffix.lower() == ".dcm" or has_preamble(file)


def _check_is_volume(file: Path, frame: Dataset) -> None:
    if frame.values.ndim != 3 or frame.rgba:
        raise DataError(f"{file}: error: a frame of a 4D folder must be one 3D volume, this "
                        f"one has shape {_shape_text(frame.values.shape)}")


def _check_same_grid(file: Path, frame: Dataset, first: Dataset, first_name: str) -> None:
    if (frame.affine is None) != (first.affine is None):
        has, lacks = (file.name, first_name) if first.affine is None else (first_name, file.name)
        raise DataError(f"{file}: error: frame {has} has a position in patient space but "
                        f"frame {lacks} has none; every frame of a 4D folder must have the "
                        f"same grid")
    if first.affine is None:
        return  # both without geometry: the shapes, checked already, are the grid
    shape = frame.values.shape
    corners = np.array([(i, j, k, 1.0) for i, j, k in itertools.product(
        (0, shape[0] - 1), (0, shape[1] - 1), (0, shape[2] - 1))]).T
    gap = np.abs((np.asarray(frame.affine) - np.asarray(first.affine)) @ corners).max()
    voxel = min(first.spacing[:3])
    if gap > GRID_TOLERANCE_VOXELS * voxel:
        raise DataError(f"{file}: error: frame {file.name} lies on another grid than the "
                        f"first frame {first_name} (its corners are up to {gap:.3g} mm away); "
                        f"every frame of a 4D folder must have the same grid")


def _shape_text(shape: tuple[int, ...]) -> str:
    return "x".join(str(n) for n in shape)
