"""Drop-cutter speed: ours on the exact faces against OpenCAMLib's BatchDropCutter on the STL
of the same part, on the same points, in the same process.

The points are the CL points of a zig-zag along X over the whole test part (passes every
`step` mm, a point every `step` mm along them, R = 5 mm). OpenCAMLib runs on three meshes of
the part: about 10 000 triangles (the size its quoted 10-12 thousand CL points per second
refer to), the part's STL at the download defaults (0.01 mm, 5 deg), and a fine one.
OpenCAMLib answers the tool tip, we answer the ball centre: tip = centre - R. The height
difference is the mesh's chordal error (a ball on a mesh sits below or above the exact
surface by up to the sagitta), so it is printed with each mesh; the
largest differences are settled by our slow exact twin (sphere tracing on the exact
distance), which says which side is right.

Our kernel is numba-compiled: the first call (compile or cache load) is not measured.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import opencamlib as ocl

from cad.export import mesh
from service.geometry.ball_drop import drop_cutter_reference
from service.geometry.nominal import nominal_part

R = 5.0
THREADS = 2
# (label, chordal tolerance mm, angle deg): ~10 000 triangles (the size OpenCAMLib's quoted
# speed refers to), the STL download's defaults, and a fine mesh
MESHES = (("10k-triangle STL", 0.03, 10.0), ("STL at download defaults", 0.01, 5.0), ("fine STL", 0.001, 2.0))
TWIN_CHECKS = 10  # per mesh, the largest height differences checked against the slow twin


def ocl_surface(m) -> ocl.STLSurf:
    s = ocl.STLSurf()
    v = m.vertices
    for a, b, c in m.triangles:
        s.addTriangle(ocl.Triangle(ocl.Point(*v[a]), ocl.Point(*v[b]), ocl.Point(*v[c])))
    return s


def ocl_drop(surf: ocl.STLSurf, xs: np.ndarray, ys: np.ndarray, z_min: float) -> tuple[np.ndarray, float]:
    """Tool-tip heights from BatchDropCutter and the seconds its run() took (the points are
    appended before the clock starts)."""
    bdc = ocl.BatchDropCutter()
    bdc.setSTL(surf)
    bdc.setCutter(ocl.BallCutter(2 * R, 4 * R))
    bdc.setThreads(THREADS)
    for x, y in zip(xs, ys, strict=True):
        bdc.appendPoint(ocl.CLPoint(float(x), float(y), z_min))
    t = time.perf_counter()
    bdc.run()
    sec = time.perf_counter() - t
    return np.array([p.z for p in bdc.getCLPoints()]), sec


def zigzag_points(part, step: float) -> tuple[np.ndarray, np.ndarray]:
    x0, y0, _, x1, y1, _ = part.box
    xs = np.arange(x0 - 0.7 * R, x1 + 0.7 * R + 1e-9, step)
    ys = np.arange(y0 - 0.7 * R, y1 + 0.7 * R + 1e-9, step)
    X, Y = np.meshgrid(xs, ys)
    X[1::2] = X[1::2, ::-1]  # zig-zag: every other pass backwards
    return X.ravel(), Y.ravel()


def main(step: float = 1.0) -> None:
    t = time.perf_counter()
    part = nominal_part()
    print(f"nominal part: {time.perf_counter() - t:.2f} s")
    xs, ys = zigzag_points(part, step)
    z_min = part.box[2] - 1.0
    dropper = part.dropper(R)
    dropper.drop(xs[:2000], ys[:2000])  # numba: compile or load the cache, not measured
    t = time.perf_counter()
    ours = dropper.drop(xs, ys)
    t_ours = time.perf_counter() - t
    rate_ours = len(xs) / t_ours
    print(f"{len(xs):,} CL points (zig-zag over the part, every {step} mm), ball R = {R} mm, {THREADS} threads\n")
    print(f"millcert DropCutter, exact faces: {t_ours:7.2f} s  {rate_ours:10,.0f} CL points/s")
    tip = ours.z - R
    # where OpenCAMLib's answer departs from ours by more than the mesh could explain, say on
    # which feature our contact lies (the 2R slot: a mesh ball grazing both walls stops on them)
    on_part = np.isfinite(tip)
    feature = np.full(len(xs), "", dtype=object)
    feature[on_part] = part.face_features[part.projector.project(ours.P[on_part]).face]
    worst = set()
    for label, tol, angle in MESHES:
        t = time.perf_counter()
        m = mesh(part.part, tol, angle)
        surf = ocl_surface(m)
        t_mesh = time.perf_counter() - t
        z, t_ocl = ocl_drop(surf, xs, ys, z_min)
        rate = len(xs) / t_ocl
        on = np.isfinite(tip) & (z > z_min + 1e-6)  # OpenCAMLib leaves z_min where it meets nothing
        diff = np.abs(z[on] - tip[on])
        print(
            f"OpenCAMLib BatchDropCutter, {label} ({len(m.triangles):,} triangles, {tol} mm / {angle:g} deg; "
            f"mesh + STLSurf {t_mesh:.1f} s):"
        )
        print(f"    {t_ocl:7.2f} s  {rate:10,.0f} CL points/s   ours / OpenCAMLib = {rate_ours / rate:6.2f}x")
        print(
            f"    |tip height difference|: median {np.median(diff):.2e} mm, p99 {np.quantile(diff, 0.99):.2e} mm, "
            f"max {diff.max():.2e} mm (mesh chordal tolerance {tol} mm); "
            f"points where only one meets the part: {int(np.sum(np.isfinite(tip) != (z > z_min + 1e-6)))}"
        )
        far = np.nonzero(on)[0][diff > 2 * tol]
        if len(far):
            feats, counts = np.unique(feature[far], return_counts=True)
            where = ", ".join(f"{f} {c}" for f, c in sorted(zip(feats, counts, strict=True), key=lambda t: -t[1]))
            print(
                f"    differences over twice the mesh tolerance: {len(far)} points, by our contact's feature: {where}"
            )
        worst.update(np.nonzero(on)[0][np.argsort(-diff)[:TWIN_CHECKS]].tolist())
    # the largest disagreements, settled by the slow exact twin (sphere tracing on the exact distance)
    idx = np.array(sorted(worst))
    traced = drop_cutter_reference(part.projector, xs[idx], ys[idx], R, part.box[5] + 2 * R, part.box[2] - 2 * R)
    print(
        f"\nat the {len(idx)} largest disagreements, ours - exact slow twin (sphere tracing): "
        f"max |dz| = {np.nanmax(np.abs(ours.z[idx] - traced)):.1e} mm"
    )


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:2]))
