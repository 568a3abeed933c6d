"""The paper's validation experiment (§5, fig. 10) redone: technique a (drop-cutter zig-zag on
the exact faces) and technique b (offset surfaces CL = CC + R n, no interference check) on the
whole test part at Mt = hc = 0.01 mm, R = 5 mm, both checked on the same grid. Writes
docs/validation.png (status and deviation maps side by side) and docs/validation.md (the
table per feature). Run: python docs/make_validation.py [grid step, default 0.2]"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cad.layout import FEATURE_BY_ID, FEATURES
from service.check.maps import write_comparison
from service.check.report import summarize
from service.check.statuses import EXCESS, GOUGE, STATUSES
from service.check.validation import BULL_CORNER, experiment
from service.geometry.nominal import nominal_part

R, MT, HC = 5.0, 0.01, 0.01
TECHNIQUES = {
    "a": "technique a (drop-cutter)",
    "b": "technique b (offset surfaces)",
    "a-bull": f"technique a, bull-nose D{2 * R:g} r{BULL_CORNER:g}",
}


def _cell(d: dict | None) -> str:
    """What one technique left out of band on one feature."""
    if d is None or not any(d[c] for c in ("unreachable", "concave", "toolpath")):
        return "in band"
    parts = []
    if d["toolpath"]:
        parts.append(f"**{d['toolpath']:,} toolpath**")
    if d["concave"]:
        parts.append(f"{d['concave']:,} concave")
    if d["unreachable"]:
        parts.append(f"{d['unreachable']:,} unreachable")
    worst = []
    if d["worst_gouge"] < 0:
        worst.append(f"gouge {d['worst_gouge']:.3f}")
    if d["worst_excess"] > 0:
        worst.append(f"excess {d['worst_excess']:.3f}")
    return ", ".join(parts) + (f" (worst {', '.join(worst)})" if worst else "")


def _why(a: dict | None, b: dict | None, bull: dict | None) -> str:
    """The reading of the three cells, from what the classes say."""
    notes = []
    for name, d in (("a", a), ("b", b), ("bull", bull)):
        if d is None:
            continue
        if d["toolpath"] and d["worst_gouge"] <= -2 * R + 0.1:
            notes.append(
                f"{name}: the ball centred R on the wrong side of the face (its parametric normal points "
                "into the solid): gouges of 2R"
            )
        if d["tight_gouges"]:
            notes.append(
                f"{name}: {d['tight_gouges']:,} gouges on a concave face of radius below R (its offset "
                "crosses itself: the ball enters the opposite side)"
            )
        if d["toolpath"] and -2 * R + 0.1 < d["worst_gouge"] < -MT and d["tight_gouges"] < d["toolpath"]:
            notes.append(f"{name}: the offset of one face runs the ball into a neighbour (no interference check)")
        elif d["toolpath"] and d["worst_gouge"] >= -MT:
            notes.append(f"{name}: material the toolpath left where the tool could go")
        if d["concave"]:
            notes.append(f"{name}: material at a concave place tighter than the tool (a wall's foot, a radius below R)")
        if d["unreachable"]:
            notes.append(f"{name}: out of the {'bull-nose' if name == 'bull' else 'ball'}'s reach in 3 axes")
    return "; ".join(notes) or "-"


def main(grid_step: float = 0.2) -> None:
    t = time.perf_counter()
    part = nominal_part()
    runs = experiment(part, R, MT, HC, grid_step=grid_step, runs=tuple(TECHNIQUES))
    seconds = time.perf_counter() - t
    results = {k: runs[k]["explained"].result for k in TECHNIQUES}
    write_comparison(
        [(TECHNIQUES[k], results[k]) for k in TECHNIQUES],
        ROOT / "docs" / "validation.png",
        "The paper's fig. 10 redone:",
    )
    lines = [
        "# Validation: the paper's experiment redone",
        "",
        "Thiebaut, Lartigue & Duc (1999, §5, fig. 10) certified two CAM techniques on the test part:",
        "technique a was out of tolerance only where the concave radius is below the tool's;",
        "technique b also failed on the butterfly (normal inversion, 0.5 mm), on concave surfaces",
        "machined by the side of the tool (0.09 mm) and on the block sides (-0.12 mm). millcert has",
        "both techniques (`millcert toolpath --technique a|b`, `POST /v1/toolpaths`) and checks them",
        "here the way it checks any toolpath: the machined surface from the Z-buffer of the tool's",
        "envelope, each point projected onto the exact faces. A third run is technique a with a",
        f"bull-nose end mill (D {2 * R:g}, corner r {BULL_CORNER:g} mm, its step-over fitted to the surface),",
        "which the paper did not have: what a CAM's semi-finishing tool leaves, and where it cannot",
        "reach (its flat bottom fits no groove, its corner no foot of a wall tighter than r).",
        "",
        f"Ball R = {R:g} mm, Mt = hc = {MT} mm (band [{-MT}, {MT + HC}] mm), grid step {grid_step} mm,",
        f"whole part. Made by `python docs/make_validation.py {grid_step}` in {seconds:.0f} s.",
        "",
        "![The three runs: status maps on top, deviation maps below](validation.png)",
        "",
        "| | " + " | ".join(TECHNIQUES[k] for k in TECHNIQUES) + " |",
        "|---|---|---|---|",
    ]
    lines.append("| CL points | " + " | ".join(f"{len(runs[t]['path']):,}" for t in TECHNIQUES) + " |")
    lines.append("| verdict | " + " | ".join(f"`{summarize(results[t])['verdict']}`" for t in TECHNIQUES) + " |")
    for s, name in enumerate(STATUSES):
        lines.append(f"| {name} | " + " | ".join(f"{int(np.sum(results[t].status == s)):,}" for t in TECHNIQUES) + " |")
    lines.append(
        "| worst gouge (mm) | "
        + " | ".join(
            f"{(results[t].e[results[t].status == GOUGE].min() if np.any(results[t].status == GOUGE) else 0):.3f}"
            for t in TECHNIQUES
        )
        + " |"
    )
    lines.append(
        "| worst excess (mm) | "
        + " | ".join(
            f"{(results[t].e[results[t].status == EXCESS].max() if np.any(results[t].status == EXCESS) else 0):.3f}"
            for t in TECHNIQUES
        )
        + " |"
    )
    lines += [
        "",
        "## Per feature",
        "",
        "Each out-of-band grid point is put in one class (`service.check.validation.explain`):",
        "**toolpath** — the toolpath's own error, and every gouge; *concave* — an excess within",
        "R + s/2 of a concave edge or on a concave face of radius below R (the part and the tool,",
        "not the toolpath, leave that material); *unreachable* — the checking means already says",
        "the ball cannot get there in 3 axes. The feature is that of the face each point projects to.",
        "",
        "| feature | type | what it provokes | " + " | ".join(TECHNIQUES[k] for k in TECHNIQUES) + " | why |",
        "|---|---|---|---|---|---|---|",
    ]
    for f in FEATURES:
        a = runs["a"]["explained"].summary.get(f.id)
        b = runs["b"]["explained"].summary.get(f.id)
        bull = runs["a-bull"]["explained"].summary.get(f.id)
        lines.append(
            f"| `{f.id}` | {f.defect_type or '-'} | {FEATURE_BY_ID[f.id].description} | {_cell(a)} | "
            f"{_cell(b)} | {_cell(bull)} | {_why(a, b, bull)} |"
        )
    lines += [
        "",
        "## Against the paper",
        "",
        "- **Technique a** behaves as the paper's: no gouge beyond -Mt anywhere, and every",
        "  out-of-band point is where the ball cannot go (within R of a wall's foot, in the grooves",
        "  tighter than R, under the overhang): `unreachable`, not the toolpath's.",
        "  `tests/service/test_toolpaths.py` asserts it on the whole part.",
        "- **Bull-nose.** Technique a with the bull-nose end leaves no gouge anywhere (its",
        "  drop-cutter on the exact faces: the corner balls over the flat disc), and what it cannot",
        "  reach — every groove (its flat bottom), the feet of walls within its corner radius, the",
        "  cuboids' sides — is `unreachable` by its own shape's reachability, not the toolpath's.",
        "  Its step-over is fitted to the surface as the ball's is: on the horizontal planes the",
        "  flat one of its profile (2(R - r) + 2 sqrt(2 r hc - hc^2) = 6.4 mm), on the slopes and",
        "  curved faces, where the corner (r = 2 mm) cuts, the step at which the two swept tools'",
        "  envelopes cross under hc between the contacts (0.2 mm on the tetrahedron's 60 deg",
        "  faces, 0.3-0.6 mm on the dome). Its passes are some eleven times the flat step-over's;",
        "  before, with that step-over everywhere, the cusps on every curved face were millimetres",
        "  high and `toolpath` excess. What excess is left is counted in the table above.",
        "- **Butterfly.** The paper's technique b machined the adjoined plane at the patch's",
        "  altitude: 0.5 mm. Ours follows the patch's parametric normal as the surface gives it;",
        "  on the half where it points into the solid the ball centre is R below the surface: a",
        "  gouge of exactly 2R. Same cause (the normal inversion is not treated), another CAM's",
        "  symptom; the test asserts the 2R gouge on the inverted half and the band on the other.",
        "- **Concave places.** The paper found excess up to 0.09 mm on concave surfaces of radius",
        "  slightly above R machined by the side of the tool. Here the offset of a concave face",
        "  of radius above R is exact, so those faces are in band; the faces of radius below R",
        "  (the small groove, the narrow end of the evolving groove) gouge, their offset crossing",
        "  itself, and every wall's foot gouges because the offset of the floor runs the ball into",
        "  the wall (no interference check).",
        "- **Block sides.** The paper's -0.12 mm on the sides x = 0 and x = 200 had no apparent",
        "  reason; the sides are vertical, not checkable from above (a CMM's business), and",
        "  neither technique here leaves anything there.",
        "- **Right cylinder.** The paper's systematic 0.1 mm was a CAD modelling error of its",
        "  technique b's model; the exact B-rep here has none.",
        "",
    ]
    (ROOT / "docs" / "validation.md").write_text("\n".join(lines))
    print(f"wrote docs/validation.png and docs/validation.md in {seconds:.0f} s")


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:2]))
