"""Customer parts: each STEP file of a folder (default: ../shared/parts, real customer models the
project never keeps) read, described and made ready for checks; a drop-cutter zig-zag over it
(a ball of R 3, passes 1/80 of its size apart) checked at 1/400 of its size; the machined
height at 30 points against a brute force of the swept ball and the deviation against
OpenCascade's own signed distance; the projection's rate on points about its faces. The test
part's check of the same kind of path, in the same process, is the reference of the rates.

Goals (#28): a 300-face STEP ready in < 10 s; a check at the same points/s as the test part's
(within 1.5x); projection >= 1 M points/s on a B-spline-heavy part; z and e within 1e-6 mm.

    python bench/parts.py [folder or files...]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service.check.admission import part_of  # noqa: E402
from service.check.certify import customer_model  # noqa: E402
from service.check.params import CheckParams, CheckRequest  # noqa: E402
from service.check.run import run_check  # noqa: E402
from service.check.statuses import GOUGE  # noqa: E402
from service.geometry.nominal import customer_nominal, nominal_part  # noqa: E402
from service.toolpath.generate.drop_zigzag import zigzag  # noqa: E402
from tests.helpers.exact import occ_signed_distance, swept_ball_low  # noqa: E402

R = 3.0
SAMPLES = 30


def check_rate(part, params: CheckParams) -> tuple[object, float, float]:
    """(result, grid points per second, seconds) of a zig-zag's check over the whole part."""
    x0, y0, _, x1, y1, _ = part.box
    size = max(x1 - x0, y1 - y0)
    path = zigzag(part, R, size / 80, params.grid_step / 2, reference="center")
    run_check(path, params, part)  # warm: the kernels' first call of this part
    t = time.perf_counter()
    res = run_check(path, params, part)
    dt = time.perf_counter() - t
    return (res, path), len(res.e) / dt, dt


def exactness(part, res, path, shape) -> tuple[float, float]:
    """The largest |z - brute force| and |e - OpenCascade| over SAMPLES evaluated points."""
    rng = np.random.default_rng(1)
    judged = np.nonzero(np.isfinite(res.e))[0]
    dz = de = 0.0
    centres = path.points  # the ball's centres (reference "center")
    for k in rng.choice(judged, min(SAMPLES, len(judged)), replace=False):
        j, i = res.ij[k]
        x, y, z = res.xs[i], res.ys[j], res.z_machined[j, i]
        dz = max(dz, abs(z - swept_ball_low(x, y, centres, R)))
        de = max(de, abs(res.e[k] - occ_signed_distance(shape, (x, y, z))))
    return dz, de


def projection_rate(part) -> float:
    """Points per second of the projection on 1 M points within 1 mm of the part's surface."""
    rng = np.random.default_rng(2)
    lo, hi = np.array(part.box[:3]), np.array(part.box[3:])
    cloud = rng.uniform(lo, hi, (200_000, 3))
    near = part.projector.project(cloud)  # their feet on the faces, then points about them
    feet = near.P[np.isfinite(near.e)]
    pts = np.repeat(feet, 5, axis=0)[:1_000_000] + rng.normal(0, 0.5, (min(len(feet) * 5, 1_000_000), 3))
    part.projector.project(pts[:1000])
    t = time.perf_counter()
    part.projector.project(pts)
    return len(pts) / (time.perf_counter() - t)


def main(args: list[str]) -> None:
    from cad.customer import read_customer_part

    here = Path(__file__).resolve().parent.parent
    given = [Path(a) for a in args] or [here.parent / "shared" / "parts"]
    files = [f for g in given for f in (sorted(g.glob("*.st*p")) if g.is_dir() else [g])]
    ref_part = nominal_part()
    _, ref_rate, _ = check_rate(ref_part, CheckParams(tool_radius=R, grid_step=0.5))
    print(f"test part: {ref_rate:,.0f} grid points/s checked (zig-zag, R {R:g}, grid 0.5 mm)")
    print(f"{'part':34} {'faces':>5} {'ready s':>7} {'grid':>6} {'points':>8} {'pts/s':>9} {'ratio':>5} "
          f"{'gouges':>6} {'|dz| max':>9} {'|de| max':>9} {'proj/s':>9}")  # fmt: skip
    for f in files:
        t = time.perf_counter()
        try:
            model = customer_model(f)
        except Exception as exc:  # noqa: BLE001 — a refused file is a line of the table
            print(f"{f.name:34} refused: {exc}")
            continue
        part = customer_nominal(model.file, model.doc["sha256"])
        part.dropper(R)
        ready = time.perf_counter() - t
        x0, y0, _, x1, y1, _ = part.box
        g = round(max(x1 - x0, y1 - y0) / 400, 3)
        ref = part_of(CheckRequest(tool_radius=R, part=model.doc["id"]), R, model.doc)
        (res, path), rate, _ = check_rate(part, CheckParams(tool_radius=R, grid_step=g, part=ref))
        shape = read_customer_part(Path(f).read_bytes()).shape  # the model as sent, for OpenCascade
        dz, de = exactness(part, res, path, shape)
        print(f"{f.name[:34]:34} {len(part.part.faces):5d} {ready:7.1f} {g:6.3f} {len(res.e):8,d} {rate:9,.0f} "
              f"{ref_rate / rate:5.2f} {int((res.status == GOUGE).sum()):6d} {dz:9.1e} {de:9.1e} "
              f"{projection_rate(part):9,.0f}")  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
