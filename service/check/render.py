"""The simulated part as a photograph would show it (paper §4.2, visual analysis): the
Z-buffer's height field lit at a grazing angle, so that what the eye finds on a milled part
shows on the simulated one — scallops between passes, marks where the tool reverses, gouges
at edges, uncut islands (the flat stock top, in a warmer tone). One picture of the whole
part, one mosaic of every feature zoomed to its footprint."""

from __future__ import annotations

import math
import os

import numpy as np

from service.check.statuses import UNCUT

# light from the north-west (the usual shaded-relief convention), 25 degrees above the
# horizon: low enough that a 10-micron scallop throws a visible shade at a 0.1 mm grid
AZIMUTH_DEG = 315.0
ELEVATION_DEG = 25.0
EXAGGERATION = 1.0  # heights as they are: the marks are the milled part's, not a stretched one's


def shade(z: np.ndarray, step: float, azimuth: float = AZIMUTH_DEG, elevation: float = ELEVATION_DEG) -> np.ndarray:
    """Lambertian shade in [0, 1] of a height field z (rows along y, columns along x, grid
    step in mm): n · l with n the surface normal from central differences."""
    dzdy, dzdx = np.gradient(EXAGGERATION * z, step)
    az, el = math.radians(azimuth), math.radians(elevation)
    light = np.array([math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)])
    # (azimuth clockwise from +y, north: 315 degrees is towards -x, +y)
    norm = np.sqrt(dzdx * dzdx + dzdy * dzdy + 1.0)
    lit = (-dzdx * light[0] - dzdy * light[1] + light[2]) / norm
    return np.clip(lit, 0.0, 1.0)


def _rgb(res, window: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """The shaded image (ny, nx, 3), uncut grid points tinted: a steel grey, the stock top amber."""
    z = np.asarray(res.z_machined, dtype=np.float64)
    j0, j1, i0, i1 = window or (0, z.shape[0], 0, z.shape[1])
    z = z[j0:j1, i0:i1]
    lit = shade(z, res.params.grid_step)
    grey = 0.25 + 0.75 * lit
    rgb = np.repeat(grey[..., None], 3, axis=2) * np.array([0.92, 0.95, 1.0])
    uncut = np.zeros(z.shape, bool)
    if len(res.ij):
        jj, ii = res.ij[:, 0], res.ij[:, 1]
        mask = np.zeros(res.z_machined.shape, bool)
        mask[jj[res.status == UNCUT], ii[res.status == UNCUT]] = True
        uncut = mask[j0:j1, i0:i1]
    rgb[uncut] = rgb[uncut] * np.array([1.0, 0.82, 0.45])
    return np.clip(rgb, 0.0, 1.0)


def feature_windows(res, margin_mm: float = 3.0) -> list[tuple[str, tuple[int, int, int, int]]]:
    """(feature, (j0, j1, i0, i1)) of each feature's grid points, with a margin; the block,
    which is everywhere, is left out."""
    if not len(res.ij):
        return []
    feats = np.asarray(res.part.face_features)[np.asarray(res.face)]
    pad = int(math.ceil(margin_mm / res.params.grid_step))
    ny, nx = res.z_machined.shape
    out = []
    for f in dict.fromkeys(feats.tolist()):
        if f == "block":
            continue
        m = feats == f
        jj, ii = res.ij[m, 0], res.ij[m, 1]
        if len(jj) < 4:
            continue
        out.append(
            (
                f,
                (
                    max(0, jj.min() - pad),
                    min(ny, jj.max() + pad + 1),
                    max(0, ii.min() - pad),
                    min(nx, ii.max() + pad + 1),
                ),
            )
        )
    return out


def write_render(res, path: str | os.PathLike, title: str = "") -> None:
    """PNG of the whole simulated part, shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = res.params.grid_step
    extent = (res.xs[0] - g / 2, res.xs[-1] + g / 2, res.ys[0] - g / 2, res.ys[-1] + g / 2)
    aspect = (extent[3] - extent[2]) / max(1e-9, extent[1] - extent[0])
    fig, ax = plt.subplots(figsize=(11, 11 * min(1.6, max(0.4, aspect)) + 0.6))
    ax.imshow(_rgb(res), origin="lower", extent=extent, interpolation="bilinear")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(
        (title + "  " if title else "")
        + f"simulated surface, lit at {ELEVATION_DEG:g}° from the north-west (grid {g:g} mm; amber: uncut)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def write_feature_renders(res, path: str | os.PathLike, columns: int = 4) -> None:
    """PNG mosaic: every feature zoomed to its footprint, shaded the same way."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    windows = feature_windows(res) or [("(no feature on the grid)", (0, len(res.ys), 0, len(res.xs)))]
    columns = min(columns, len(windows))
    rows = math.ceil(len(windows) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4 * columns, 3.7 * rows), squeeze=False)
    g = res.params.grid_step
    for ax in axes.flat:
        ax.axis("off")
    for ax, (name, (j0, j1, i0, i1)) in zip(axes.flat, windows, strict=False):
        extent = (res.xs[i0] - g / 2, res.xs[i1 - 1] + g / 2, res.ys[j0] - g / 2, res.ys[j1 - 1] + g / 2)
        ax.imshow(_rgb(res, (j0, j1, i0, i1)), origin="lower", extent=extent, interpolation="bilinear")
        ax.set_title(name, fontsize=10)
        ax.axis("on")
        ax.tick_params(labelsize=7)
    fig.suptitle(f"the simulated surface of each feature (grid {g:g} mm, lit at {ELEVATION_DEG:g}°)")
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")
    plt.close(fig)
