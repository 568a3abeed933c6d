"""A picture of the part: top view and isometric view, faces coloured by feature."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from cad.export import Mesh, mesh  # noqa: E402
from cad.testpart import TestPart  # noqa: E402


def feature_colours(part: TestPart) -> dict[str, tuple]:
    cmap = plt.get_cmap("tab20")
    out = {}
    for i, f in enumerate(part.features):
        out[f.id] = (0.82, 0.82, 0.80, 1.0) if f.id == "block" else cmap(i % 20)
    return out


def render(part: TestPart, path: str | os.PathLike, m: Mesh | None = None, dpi: int = 110) -> None:
    """Write a PNG with a top view and an isometric view of the part."""
    if m is None:
        m = mesh(part, 0.05, 8.0)
    colours = feature_colours(part)
    feat = np.array([colours[part.labels[i].feature] for i in m.face_index])
    tri = m.vertices[m.triangles]
    # simple Lambert shading so that the relief reads
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]  # slivers have a tiny normal
    fig = plt.figure(figsize=(15, 7.2))
    views = [("top view", 90, -90), ("isometric view", 32, -60)]
    for k, (title, elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        light = np.array([-0.35, -0.5, 0.8])
        light /= np.linalg.norm(light)
        shade = 0.45 + 0.55 * np.clip(n @ light, 0, 1)
        rgb = feat.copy()
        rgb[:, :3] *= shade[:, None]
        coll = Poly3DCollection(tri, facecolors=rgb, edgecolors="none", linewidths=0)
        ax.add_collection3d(coll)
        ax.set_xlim(0, 200)
        ax.set_ylim(0, 200)
        ax.set_zlim(-40, 40)
        ax.set_box_aspect((200, 200, 80))
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(title)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        if elev == 90:
            ax.set_zticks([])
    handles = [
        Patch(color=colours[f.id], label=f"{f.id} (type {f.defect_type})" if f.defect_type else f.id)
        for f in part.features
    ]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8, frameon=False)
    fig.suptitle(f"millcert test part, tool radius R = {part.params.tool_radius:g} mm")
    fig.subplots_adjust(left=0.02, right=0.98, top=0.93, bottom=0.12, wspace=0.02)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
