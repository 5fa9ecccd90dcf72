"""The DVH plot (matplotlib, imported only here and only when a plot is asked for):

1. one cumulative curve per ROI, volume in % of the ROI against dose in Gy, in the ROI's
   ROIDisplayColor, named in the legend;
2. with a prescription, a second dose axis on top in % of it;
3. for a dose per phase, the band: the mean of the phases' curves (dashed) with their
   minimum-maximum envelope shaded, beside the plan dose's curve where there is one (the
   legend names each ROI once, and the band and the dashed line once).

A `matplotlib.figure.Figure` on the Agg canvas, never pyplot: no window, no global
state, the same picture in a notebook, a script or `shadie dvh --plot`.
"""

from __future__ import annotations

import io

import numpy as np

from ..atomic import write_with


def figure(result, width: float = 8.0, height: float = 5.0, dpi: int = 100):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    step = result.width
    phases = 0
    for r in result.rois:
        colour = tuple(c / 255 for c in r.colour) if r.colour else None
        if r.stats is not None:
            doses, cumulative, _ = r.stats.curve(step)
            ax.plot(doses, 100 * cumulative, color=colour, lw=1.6, label=r.name)
        if r.phases:
            phases = len(r.phases)
            top = max(p.stats.maximum for p in r.phases)
            doses = np.arange(int(np.ceil(top / step)) + 2) * step
            curves = np.array([[100 * p.stats.V(d) for d in doses] for p in r.phases])
            ax.fill_between(doses, curves.min(axis=0), curves.max(axis=0), color=colour,
                            alpha=0.25, lw=0)
            ax.plot(doses, curves.mean(axis=0), color=colour, lw=1.2, ls="--",
                    label=None if r.stats is not None else r.name)
    if phases:  # what the band and the dashed line are, once
        ax.fill_between([], [], [], color="grey", alpha=0.25, lw=0,
                        label=f"min-max over {phases} phases")
        ax.plot([], [], color="grey", ls="--", label="mean of the phases")
    ax.set_xlabel("dose (Gy)")
    ax.set_ylabel("volume (% of the ROI)")
    ax.set_ylim(0, 102)
    ax.set_xlim(left=0)
    ax.grid(True, alpha=0.3)
    prescription = result.prescription_gy
    if prescription:
        scale = 100.0 / float(prescription)

        def to_percent(dose):
            return np.asarray(dose) * scale

        def to_gy(percent):
            return np.asarray(percent) / scale

        top_axis = ax.secondary_xaxis("top", functions=(to_percent, to_gy))
        top_axis.set_xlabel(f"dose (% of the prescription, {prescription:g} Gy)")
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    title = result.dose.get("description", "")
    fig.suptitle(f"DVH: {title}" if title else "DVH", fontsize="medium")
    fig.tight_layout()
    return fig


def png_bytes(result, **options) -> bytes:
    fig = figure(result, **options)
    out = io.BytesIO()
    fig.savefig(out, format="png")
    return out.getvalue()


def save(fig, path) -> None:
    """Written atomically, the format by the suffix (PNG, SVG, PDF)."""
    from pathlib import Path

    target = Path(path)
    write_with(target, lambda tmp: fig.savefig(tmp, format=target.suffix.lstrip(".").lower()
                                               or "png"), target.suffix)
