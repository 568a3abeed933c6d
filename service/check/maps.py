"""The maps of a check (paper fig. 10): a top view coloured by status and one of the signed
deviation, for one check or several side by side."""

from __future__ import annotations

import os

import numpy as np

from service.check.statuses import STATUS_COLOURS, STATUSES
from service.check.stored import Result


def _grids(res: Result):
    ny, nx = len(res.ys), len(res.xs)
    st = np.full((ny, nx), np.nan)
    ev = np.full((ny, nx), np.nan)
    jj, ii = res.ij[:, 0], res.ij[:, 1]
    st[jj, ii] = res.status
    ev[jj, ii] = res.e
    g = res.params.grid_step
    extent = (res.xs[0] - g / 2, res.xs[-1] + g / 2, res.ys[0] - g / 2, res.ys[-1] + g / 2)
    return st, ev, extent


def status_panel(ax, res: Result, title: str = "status of each grid point", counts=None) -> None:
    """The paper's fig. 10: top view coloured by status, with the counts in the legend."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    st, _, extent = _grids(res)
    cmap = ListedColormap([STATUS_COLOURS[s] for s in STATUSES])
    ax.imshow(
        st, origin="lower", extent=extent, cmap=cmap, vmin=-0.5, vmax=len(STATUSES) - 0.5, interpolation="nearest"
    )
    if counts is None:  # the points drawn (a raster's cells: give the report's own counts)
        counts = np.bincount(res.status, minlength=len(STATUSES))
    ax.legend(
        handles=[Patch(color=STATUS_COLOURS[s], label=f"{s} ({counts[k]:,})") for k, s in enumerate(STATUSES)],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.08),
        ncol=3,
        fontsize=8,
        frameon=False,
    )
    ax.set_title(title)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")


def deviation_panel(fig, ax, res: Result, title: str | None = None) -> None:
    """The signed deviation e on a diverging map saturated at the band."""
    from matplotlib.colors import TwoSlopeNorm

    _, ev, extent = _grids(res)
    band = res.params.band
    norm = TwoSlopeNorm(vmin=band.lower, vcenter=0.0, vmax=band.upper)
    im = ax.imshow(
        np.clip(ev, band.lower, band.upper),
        origin="lower",
        extent=extent,
        cmap="RdBu",
        norm=norm,
        interpolation="nearest",
    )
    cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02, extend="both")
    cb.set_label("deviation e (mm): > 0 excess, < 0 gouge; saturated at the band")
    ax.set_title(title or f"deviation, band [{band.lower:g}, {band.upper:g}] mm")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")


def _caption(res: Result) -> str:
    band = res.params.band
    f = getattr(res.params, "stride", 1)
    grid = f"grid step {res.params.grid_step / f:g} mm"
    if f > 1:
        grid += f" (a pixel: the worst of {f} × {f} grid points)"
    return f"{grid}, tool radius {res.params.tool_radius:g} mm, band [{band.lower:g}, {band.upper:g}] mm"


def write_maps(res: Result, path: str | os.PathLike, title: str = "", counts=None) -> None:
    """PNG with the status map and the deviation map (diverging, saturated at the band); the
    legend's counts are `counts` (per status) when given, else those of the points drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _, _, extent = _grids(res)
    aspect = (extent[3] - extent[2]) / max(1e-9, extent[1] - extent[0])
    fig, axes = plt.subplots(1, 2, figsize=(15, 6.8 * min(1.6, max(0.5, aspect)) + 1.2))
    status_panel(axes[0], res, counts=counts)
    deviation_panel(fig, axes[1], res)
    fig.suptitle((title + "  " if title else "") + _caption(res))
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def write_comparison(results: list[tuple[str, Result]], path: str | os.PathLike, title: str = "") -> None:
    """PNG with one column per check (same part, same grid): status maps on top, deviation
    maps below: the paper's fig. 10 for several toolpaths side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(results)
    fig, axes = plt.subplots(2, k, figsize=(7.5 * k, 14.5), squeeze=False)
    for c, (name, res) in enumerate(results):
        status_panel(axes[0, c], res, f"{name}: status")
        deviation_panel(fig, axes[1, c], res, f"{name}: deviation e")
    fig.suptitle((title + "  " if title else "") + _caption(results[0][1]))
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")
    plt.close(fig)
