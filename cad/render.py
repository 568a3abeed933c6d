"""A picture of a part: top view and isometric view, faces coloured by feature (the test
part's, or a customer's labelled model: cad.customer.LabelledModel)."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from cad.customer import LabelledModel  # noqa: E402
from cad.export import Mesh, mesh  # noqa: E402
from cad.testpart import TestPart  # noqa: E402


def customer_tolerances(part: LabelledModel) -> tuple[float, float]:
    """A picture's mesh of a customer's part: 1/2000 of its size, 8 degrees."""
    lo, hi = part_box(part)
    return max(1e-3, float((hi - lo).max()) / 2000), 8.0


def part_box(part) -> tuple[np.ndarray, np.ndarray]:
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    b = Bnd_Box()
    BRepBndLib.Add_s(part.shape, b)
    x0, y0, z0, x1, y1, z1 = b.Get()
    return np.array([x0, y0, z0]), np.array([x1, y1, z1])


GREY = (0.82, 0.82, 0.80, 1.0)  # the block's, and the faces of a customer's part in no feature


def legend(part: TestPart | LabelledModel) -> list[tuple[str, str]]:
    """(feature id, its legend) of each feature, in the part's order."""
    if isinstance(part, TestPart):
        return [(f.id, f"{f.id} (type {f.defect_type})" if f.defect_type else f.id) for f in part.features]
    return [(f, f) for f in dict.fromkeys(lab.feature for lab in part.labels)]


def feature_colours(part: TestPart | LabelledModel) -> dict[str, tuple]:
    cmap = plt.get_cmap("tab20")
    out = {}
    for i, (f, _) in enumerate(legend(part)):
        out[f] = GREY if f in ("block", "part") else cmap(i % 20)
    return out


def render(
    part: TestPart | LabelledModel, path: str | os.PathLike, m: Mesh | None = None, dpi: int = 110, title: str = ""
) -> None:
    """Write a PNG with a top view and an isometric view of the part."""
    if m is None:
        m = mesh(part, 0.05, 8.0) if isinstance(part, TestPart) else mesh(part, *customer_tolerances(part), True)
    colours = feature_colours(part)
    feat = np.array([colours[part.labels[i].feature] for i in m.face_index])
    tri = m.vertices[m.triangles]
    # simple Lambert shading so that the relief reads
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]  # slivers have a tiny normal
    if isinstance(part, TestPart):  # the block and the room its features stand in
        lo, hi = np.array([0.0, 0.0, -40.0]), np.array([200.0, 200.0, 40.0])
    else:
        lo, hi = m.vertices.min(axis=0), m.vertices.max(axis=0)
        hi = np.maximum(hi, lo + 1e-3 * max(1.0, float((hi - lo).max())))  # a flat part still has a box
    fig = plt.figure(figsize=(15, 7.2))
    views = [("top view", 90, -90), ("isometric view", 32, -60)]
    for k, (view, elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        light = np.array([-0.35, -0.5, 0.8])
        light /= np.linalg.norm(light)
        shade = 0.45 + 0.55 * np.clip(n @ light, 0, 1)
        rgb = feat.copy()
        rgb[:, :3] *= shade[:, None]
        coll = Poly3DCollection(tri, facecolors=rgb, edgecolors="none", linewidths=0)
        ax.add_collection3d(coll)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(hi - lo))
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(view)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        if elev == 90:
            ax.set_zticks([])
    handles = [Patch(color=colours[f], label=text) for f, text in legend(part)[:36]]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8, frameon=False)
    if isinstance(part, TestPart):
        title = f"millcert test part, tool radius R = {part.params.tool_radius:g} mm"
    fig.suptitle(title)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.93, bottom=0.12, wspace=0.02)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
