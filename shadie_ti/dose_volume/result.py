"""A DVH as the user reads it: per ROI its volume, statistics, D_x, V_d and curves, per
phase too (`RoiDvh`), and the whole (`DoseVolumeHistograms`) as JSON (SPEC.md, "Plan
evaluation"), CSV, a text table, a plot, and in a notebook a picture of itself.

The JSON: `{"dose": {...}, "prescription_gy": float | null, "rois": [{"number", "name",
"colour", "kind", "volume_cc", "voxel_volume_cc", "outside_dose_pct", "min", "mean",
"max", "D": {"98": Gy, ...}, "D_pct": {...} (with a prescription), "V": {"20": cc, ...},
"V_pct": {...}, "curve": {"bin_width_gy", "dose_gy", "volume_pct", "differential_pct"},
"phases": [...], "spread": {...}}], "warnings": [...]}`; `phases` and `spread` only for a
dose per phase (each phase with its own `volume_cc` where each has a structure set of its
own). Doses in Gy, volumes in cc and % of the ROI.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field

from .statistics import DoseStatistics, report_width

DEFAULT_D = (98.0, 95.0, 50.0, 2.0)
DEFAULT_V = (5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0)


def _key(x: float) -> str:
    return f"{x:g}"


@dataclass
class Phase:
    """One phase of a dose per phase: its name, its value under the phase order (30.0
    for 30 %), and the ROI's statistics under it."""

    index: int
    label: str
    value: float | None
    stats: DoseStatistics
    #: the ROI's volume in this phase, where each phase has a structure set of its own
    volume_cc: float | None = None


@dataclass
class RoiDvh:
    """One ROI's DVH. `stats` is under the plan dose (or, for a dose per phase alone, the
    mean dose over the phases, voxel by voxel); `phases` under each phase."""

    number: int
    name: str
    colour: tuple[int, int, int] | None
    kind: str
    volume_cc: float  # from the contours, as planning systems report it
    voxel_volume_cc: float  # what the samples stand for
    outside_share: float  # of the sampled volume outside the dose grid
    stats: DoseStatistics | None
    phases: list[Phase] = field(default_factory=list)

    def D(self, percent: float, phase: int | None = None) -> float:
        """D_x in Gy: the minimum dose to the hottest `percent` % of the ROI."""
        return self._stats(phase).D(percent)

    def volume(self, phase: int | None = None) -> float:
        """The ROI's volume in cc: in `phase` where each phase has a structure of its own."""
        own = self.phases[phase].volume_cc if phase is not None else None
        return own if own is not None else self.volume_cc

    def D_cc(self, cc: float, phase: int | None = None) -> float:
        """D_x for a volume in cc (D2cc): the minimum dose to the hottest `cc`."""
        volume = self.volume(phase)
        return self._stats(phase).D(100.0 * cc / volume if volume else 0)

    def V(self, dose_gy: float, phase: int | None = None) -> float:
        """V_d in % of the ROI: the share that gets at least `dose_gy`."""
        return 100.0 * self._stats(phase).V(dose_gy)

    def V_cc(self, dose_gy: float, phase: int | None = None) -> float:
        """V_d in cc."""
        return self.volume(phase) * self._stats(phase).V(dose_gy)

    def _stats(self, phase: int | None) -> DoseStatistics:
        stats = self.stats if phase is None else self.phases[phase].stats
        assert stats is not None
        return stats


@dataclass
class DoseVolumeHistograms:
    """What `shadie_ti.dvh` returns."""

    rois: list[RoiDvh]
    dose: dict
    prescription_gy: float | None
    d_levels: tuple[float, ...] = DEFAULT_D
    v_levels: tuple[float, ...] = DEFAULT_V
    warnings: list[str] = field(default_factory=list)
    bin_width: float | None = None  # of the curves; None: `report_width` of the top dose

    def roi(self, name: str) -> RoiDvh:
        """The ROI called `name` (any case)."""
        for r in self.rois:
            if r.name.casefold() == name.casefold():
                return r
        raise KeyError(f"no ROI {name!r} here ({', '.join(r.name for r in self.rois)})")

    @property
    def width(self) -> float:
        if self.bin_width:
            return self.bin_width
        top = max([s.maximum for r in self.rois for s in _all_stats(r)] or [0.0])
        return report_width(top)

    def _numbers(self, volume_cc: float, stats: DoseStatistics) -> dict:
        out: dict = {"min": stats.minimum, "mean": stats.mean, "max": stats.maximum,
                     "D": {_key(x): stats.D(x) for x in self.d_levels}}
        if self.prescription_gy:
            out["D_pct"] = {_key(x): 100.0 * stats.D(x) / self.prescription_gy
                            for x in self.d_levels}
        out["V"] = {_key(d): volume_cc * stats.V(d) for d in self.v_levels}
        out["V_pct"] = {_key(d): 100.0 * stats.V(d) for d in self.v_levels}
        return out

    def to_json(self) -> dict:
        """The JSON object of `shadie dvh --json` (the module docstring)."""
        rois = []
        for r in self.rois:
            item: dict = {"number": r.number, "name": r.name,
                          "colour": list(r.colour) if r.colour else None, "kind": r.kind,
                          "volume_cc": r.volume_cc, "voxel_volume_cc": r.voxel_volume_cc,
                          "outside_dose_pct": 100.0 * r.outside_share}
            if r.stats is not None:
                item.update(self._numbers(r.volume_cc, r.stats))
                doses, cumulative, differential = r.stats.curve(self.width)
                item["curve"] = {"bin_width_gy": self.width, "dose_gy": doses.tolist(),
                                 "volume_pct": (100 * cumulative).tolist(),
                                 "differential_pct": (100 * differential).tolist()}
            if r.phases:
                item["phases"] = [{"phase": p.value if p.value is not None else p.index,
                                   "label": p.label,
                                   **({"volume_cc": p.volume_cc} if p.volume_cc is not None
                                      else {}),
                                   **self._numbers(r.volume(n), p.stats)}
                                  for n, p in enumerate(r.phases)]
                item["spread"] = spread(r)
            rois.append(item)
        return {"dose": self.dose, "prescription_gy": self.prescription_gy, "rois": rois,
                "warnings": list(self.warnings)}

    def rows(self) -> list[dict]:
        """One row per ROI (and per ROI and phase): the numbers of the CSV and the table."""
        out = []
        for r in self.rois:
            entries = ([("", r.stats, r.volume_cc)] if r.stats is not None else []) + \
                [(p.label, p.stats, r.volume(n)) for n, p in enumerate(r.phases)]
            for phase, stats, volume in entries:
                row = {"number": r.number, "name": r.name, "phase": phase,
                       "volume_cc": volume, "outside_dose_pct": 100 * r.outside_share,
                       "min_gy": stats.minimum, "mean_gy": stats.mean, "max_gy": stats.maximum}
                row.update({f"D{_key(x)}_gy": stats.D(x) for x in self.d_levels})
                if self.prescription_gy:
                    row.update({f"D{_key(x)}_pct": 100 * stats.D(x) / self.prescription_gy
                                for x in self.d_levels})
                row.update({f"V{_key(d)}Gy_cc": volume * stats.V(d) for d in self.v_levels})
                row.update({f"V{_key(d)}Gy_pct": 100 * stats.V(d) for d in self.v_levels})
                out.append(row)
        return out

    def to_csv(self) -> str:
        rows = self.rows()
        text = io.StringIO()
        if rows:
            writer = csv.DictWriter(text, fieldnames=list(rows[0]), lineterminator="\n")
            writer.writeheader()
            for row in rows:
                writer.writerow({k: f"{v:.6g}" if isinstance(v, float) else v
                                 for k, v in row.items()})
        return text.getvalue()

    def text(self) -> str:
        """The table `shadie dvh` prints."""
        head = f"{self.dose.get('path', '')}: {self.dose.get('description', '')}"
        if self.prescription_gy:
            head += f", prescription {self.prescription_gy:g} Gy"
        d_cols = [f"D{_key(x)}" for x in self.d_levels]
        rows = self.rows()
        names = [row["name"] + (f" [{row['phase']}]" if row["phase"] else "") for row in rows]
        width = max([16, *map(len, names)])
        lines = [head, f"  {'ROI':<{width}} {'volume cc':>9} {'min':>6} {'mean':>6} "
                       f"{'max':>6} " + " ".join(f"{c:>6}" for c in d_cols) + "  (Gy)"]
        for name, row in zip(names, rows):
            lines.append(f"  {name:<{width}} {row['volume_cc']:9.2f} {row['min_gy']:6.2f} "
                         f"{row['mean_gy']:6.2f} {row['max_gy']:6.2f} "
                         + " ".join(f"{row[c + '_gy']:6.2f}" for c in d_cols))
        for r in self.rois:
            if r.phases:
                s = spread(r)
                lines.append(f"  {r.name}: over {len(r.phases)} phases D95 "
                             f"{s['D95'][0]:.2f}-{s['D95'][1]:.2f} Gy, mean "
                             f"{s['mean'][0]:.2f}-{s['mean'][1]:.2f} Gy")
        return "\n".join(lines)

    def plot(self, path=None, **options):
        """The DVH plot (matplotlib; `plot.figure`): written to `path` when given, the
        figure returned."""
        from .plot import figure, save

        fig = figure(self, **options)
        if path is not None:
            save(fig, path)
        return fig

    def _repr_png_(self) -> bytes:
        from .plot import png_bytes

        return png_bytes(self)

    def _repr_html_(self) -> str:
        import base64

        picture = base64.b64encode(self._repr_png_()).decode("ascii")
        cells = "".join(f"<th>{c}</th>" for c in ("ROI", "volume cc", "min", "mean", "max",
                                                   *[f"D{_key(x)}" for x in self.d_levels]))
        body = "".join(
            "<tr>" + "".join(f"<td>{v}</td>" for v in (
                row["name"] + (f" [{row['phase']}]" if row["phase"] else ""),
                f"{row['volume_cc']:.2f}", f"{row['min_gy']:.2f}", f"{row['mean_gy']:.2f}",
                f"{row['max_gy']:.2f}", *[f"{row[f'D{_key(x)}_gy']:.2f}"
                                          for x in self.d_levels])) + "</tr>"
            for row in self.rows())
        return (f'<div><img src="data:image/png;base64,{picture}"/><table><tr>{cells}</tr>'
                f"{body}</table><p>doses in Gy</p></div>")


def _all_stats(r: RoiDvh) -> list[DoseStatistics]:
    return ([r.stats] if r.stats is not None else []) + [p.stats for p in r.phases]


def spread(r: RoiDvh) -> dict:
    """Over the phases: the lowest and highest D95, mean (and D2, D98) of the ROI."""
    d95 = [p.stats.D(95) for p in r.phases]
    means = [p.stats.mean for p in r.phases]
    return {"D95": [min(d95), max(d95)], "mean": [min(means), max(means)],
            "D2": [min(p.stats.D(2) for p in r.phases), max(p.stats.D(2) for p in r.phases)],
            "D98": [min(p.stats.D(98) for p in r.phases),
                    max(p.stats.D(98) for p in r.phases)]}
