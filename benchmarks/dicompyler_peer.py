"""dicompyler-core (0.5.6), the common Python DVH, as the peer of `shadie_ti.dvh`.

Its 0.5.6 (the last on PyPI) imports `pydicom.dicomio.read_file`, which pydicom 3 removed
(now `pydicom.dcmread`), and `pydicom.pixel_data_handlers.util.pixel_dtype`, which pydicom 3
deprecates (now in `pydicom.pixels.utils`; gone in pydicom 4). `dvhcalc()` puts them back
under their old names before it imports dicompylercore (and quiets the deprecation);
nothing else of pydicom changes. With it, 0.5.6 runs under pydicom 3.0.

`peer_dvh(rs, rd, roi)` returns its numbers for one ROI: the volume (cc), mean, min and
max (Gy), and D_x read from its cumulative curve (bins of 0.01 Gy) by linear
interpolation, as ours are (its own `D95` statistic is the nearest bin to the volume, not
interpolated, and returns 0 Gy where the curve is flat around it).
"""

from __future__ import annotations

import sys
import types
import warnings

import numpy as np


def dvhcalc():
    """dicompylercore.dvhcalc, importable under pydicom 3."""
    import pydicom
    import pydicom.dicomio

    if not hasattr(pydicom.dicomio, "read_file"):
        pydicom.dicomio.read_file = pydicom.dcmread
    if "pydicom.pixel_data_handlers.util" not in sys.modules:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                import pydicom.pixel_data_handlers.util  # noqa: F401 - pydicom 2 and 3
        except ImportError:
            from pydicom.pixels.utils import pixel_dtype

            package = types.ModuleType("pydicom.pixel_data_handlers")
            util = types.ModuleType("pydicom.pixel_data_handlers.util")
            util.pixel_dtype = pixel_dtype  # type: ignore[attr-defined]
            package.util = util  # type: ignore[attr-defined]
            sys.modules.setdefault("pydicom.pixel_data_handlers", package)
            sys.modules["pydicom.pixel_data_handlers.util"] = util
    import logging

    logging.getLogger("dicompylercore").setLevel(logging.ERROR)  # "Dose plane not found"
    from dicompylercore import dvhcalc as module

    return module


def roi_numbers(rs) -> dict[str, int]:
    """ROI name -> number, as dicompyler reads the structure set."""
    dvhcalc()
    from dicompylercore import dicomparser

    return {s["name"]: int(n) for n, s in dicomparser.DicomParser(str(rs)).GetStructures()
            .items()}


def peer_dvh(rs, rd, roi: int, levels=(98.0, 95.0, 50.0, 2.0),
             interpolation_resolution=None) -> dict:
    """dicompyler's DVH of ROI number `roi`: volume (cc), mean, min, max and D_x (Gy)."""
    calc = dvhcalc().get_dvh(str(rs), str(rd), roi,
                             interpolation_resolution=interpolation_resolution)
    cumulative = np.asarray(calc.counts, np.float64)  # cc at or above each bin's edge
    edges = np.asarray(calc.bins, np.float64)[:len(cumulative)]
    share = cumulative / cumulative[0] if len(cumulative) and cumulative[0] > 0 else cumulative
    out = {"volume_cc": float(calc.volume), "mean": float(calc.mean), "min": float(calc.min),
           "max": float(calc.max), "D": {}}
    for x in levels:
        # the last edge whose share is at least x %: interpolate to the next
        b = int(np.searchsorted(-share, -x / 100, side="right")) - 1
        b = min(max(b, 0), len(share) - 2)
        drop = share[b] - share[b + 1]
        t = (share[b] - x / 100) / drop if drop > 0 else 0.0
        out["D"][f"{x:g}"] = float(edges[b] + min(max(t, 0.0), 1.0) * (edges[b + 1] - edges[b]))
    return out
