"""The ordered registry of readers (as nibabel's `imageclasses.py`), and the dispatch.

`read_dataset(path, kind, options)`:
1. resolve the path (`resolve_path`: a declared path may leave out the extension,
   `'../data/head_ct'` finds a `head_ct` folder, or else `head_ct.npy`, ...);
2. ask each reader of `READERS` in order whether it claims the file (`sniff`, cheap);
3. read it with the first that does;
4. check the result against the declared kind and apply the options
   (`readers.as_declared`).

Only this module knows the list: the readers never import it, and the frame-folder
reader is handed the readers of its frames when it is made here.
"""

from __future__ import annotations

import stat
from dataclasses import replace
from pathlib import Path

from .dataset import DataError, Dataset, Options
from .dicom import DicomFileReader, DicomSeriesReader, shared_folder_scans
from .frame_folders import FrameFolderReader
from .itk import ItkReader
from .nifti import NiftiReader
from .readers import ImageReader, NpyReader, Reader, as_declared
from .stream import materialize

#: the readers in the order they are asked; a DICOM folder reader goes before the frame
#: folder reader, which claims any other folder and so comes last
READERS: list[Reader] = [DicomSeriesReader(), DicomFileReader(), NpyReader(), ImageReader(),
                         ItkReader(), NiftiReader()]
#: a 4D folder's frames are read by the readers before it, less images (not volumes)
FRAME_READERS: tuple[Reader, ...] = tuple(r for r in READERS if not isinstance(r, ImageReader))
READERS.append(FrameFolderReader(FRAME_READERS))


def resolve_path(path: Path) -> Path:
    """`path` itself, or `path` plus a known suffix when the declaration left it out.

    Only a regular file or a folder is returned: a device (`/dev/zero`, `/dev/stdin`), a
    FIFO or a socket is refused before any reader opens it, since reading one may never
    end (docs/language.md, "Dataset paths").
    """
    try:
        found = path if path.exists() else next(
            (candidate for reader in READERS for suffix in reader.suffixes
             if (candidate := path.with_name(path.name + suffix)).exists()), None)
        mode = found.stat().st_mode if found is not None else 0
    except (OSError, ValueError) as err:  # a NUL in the path, a name too long, no access
        raise DataError(f"{str(path)!r}: error: not a usable path ({err})") from None
    if found is None:
        raise DataError(f"{path}: error: no such file or folder")
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        what = ("a character device" if stat.S_ISCHR(mode) else "a block device"
                if stat.S_ISBLK(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "a socket"
                if stat.S_ISSOCK(mode) else "not a regular file")
        raise DataError(f"{found}: error: {what}, not a data file; datasets are read from "
                        "regular files and folders")
    return found


def reading_together():
    """A block in which the datasets read share what their readers found in a folder: a
    DICOM folder's headers are read once for its CT, its dose and its ROIs
    (`dicom.shared_folder_scans`)."""
    return shared_folder_scans()


def read_dataset(path: str | Path, kind: str, options: dict | Options | None = None,
                 stream: bool = False) -> Dataset:
    """The dataset at `path`, checked against the declared `kind` (data1d ... data4d).

    `stream=True`: a volume's values are left to be read, a block at a time, where they
    are kept (a `stream.FrameSource`: `runtime.load` streams them into the field);
    otherwise they are read here into one array of the storage dtype."""
    opts = options if isinstance(options, Options) else Options.from_declaration(options or {})
    opts = replace(opts, kind=kind)  # a folder of several series is a data4d's phases
    resolved = resolve_path(Path(path))
    for reader in READERS:
        if reader.sniff(resolved):
            dataset, stored = reader.open(resolved, opts)
            break
    else:
        raise DataError(f"{resolved}: error: no reader for this file or folder (known: "
                        + ", ".join(s for r in READERS for s in r.suffixes) + ")")
    declared = as_declared(dataset, stored, kind, opts, resolved)
    return declared if stream else materialize(declared)
