"""Coverage and speed of pydicom's decoding plugins on the compressed images of pydicom's
test corpus (docs/data.md, "Transfer syntaxes"): per transfer syntax, how many files each
installed plugin decodes, and each plugin's total decoding time.

    python -m benchmarks.dicom_decoders

Needs pydicom-data (the dev extra); a plugin that is not installed is counted n/a.
"""

from __future__ import annotations

import collections
import time
import warnings
from pathlib import Path


def main() -> int:
    import pydicom
    from pydicom.pixels import get_decoder, pixel_array

    from tests.dicom_corpus import roots

    warnings.simplefilter("ignore")
    files = []
    for root in roots():
        for path in sorted(p for p in Path(root).rglob("*") if p.is_file()):
            try:
                ds = pydicom.dcmread(path)
            except Exception:  # noqa: BLE001 - not DICOM: not counted
                continue
            syntax = ds.file_meta.get("TransferSyntaxUID") if hasattr(ds, "file_meta") else None
            if syntax is not None and syntax.is_compressed and "PixelData" in ds:
                files.append((path, syntax))
    counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    seconds: dict[str, float] = collections.defaultdict(float)
    for path, syntax in files:
        try:
            decoder = get_decoder(syntax)
        except NotImplementedError:
            continue
        for plugin in ("pylibjpeg", "gdcm", "pillow", "pydicom"):
            if plugin not in decoder.available_plugins:
                counts[syntax.name][f"{plugin} n/a"] += 1
                continue
            start = time.perf_counter()
            try:
                pixel_array(path, decoding_plugin=plugin)
            except Exception:  # noqa: BLE001 - the plugin's failure is what is counted
                counts[syntax.name][f"{plugin} fails"] += 1
                continue
            seconds[plugin] += time.perf_counter() - start
            counts[syntax.name][f"{plugin} reads"] += 1
    for name, counter in sorted(counts.items()):
        print(f"{name}: " + ", ".join(f"{k} {v}" for k, v in sorted(counter.items())))
    for plugin, total in seconds.items():
        read = sum(c[f"{plugin} reads"] for c in counts.values())
        print(f"{plugin}: {read} files read in {total:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
