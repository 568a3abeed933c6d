"""A customer's STEP model read and described (cad.customer, service.geometry.customer): parts
built here with CadQuery of every quadric kind and a B-spline top, in mm, inch and metre; the
test part's own STEP with its face names; and the files a customer sends by mistake, each
refused with what it holds."""

import cadquery as cq
import pytest

from cad import catalog
from cad.customer import read_customer_part
from cad.limits import PartLimits
from service.errors import LimitError, ParameterError
from service.geometry.customer import describe_part
from tests.helpers.parts import free_form, plate, step_of, torus_ring


@pytest.fixture(scope="module")
def plate_step() -> bytes:
    return step_of(plate())


def test_a_plate_is_described_kind_by_kind_with_its_tight_box(plate_step):
    rec = describe_part(plate_step, "plate.step")
    assert rec["unit"] == "millimetre" and rec["unit_mm"] == 1.0
    assert rec["box"] == pytest.approx([0, 0, 0, 120, 80, 25], abs=1e-6)  # the dome's top at 25
    assert rec["faces_by_kind"] == {"cylinder": 6, "plane": 12, "sphere": 1}
    assert (rec["faces"], rec["solids"], rec["shells"], rec["valid"]) == (19, 1, 1, True)
    assert rec["face_ids"] == [f"face:{k}" for k in range(19)] and rec["named_faces"] == 0
    assert rec["warnings"] == []


def test_the_same_file_gives_the_same_id_and_face_ids(plate_step):
    a, b = describe_part(plate_step, "a"), describe_part(plate_step, "b")
    assert a["id"] == b["id"] and a["face_ids"] == b["face_ids"]
    assert describe_part(step_of(torus_ring()), "t")["id"] != a["id"]


@pytest.mark.parametrize(
    "build, kinds",
    [(free_form, {"bspline": 1, "plane": 5}), (torus_ring, {"cone": 1, "plane": 8, "torus": 2})],
    ids=["bspline", "torus-cone"],
)
def test_every_surface_kind_is_named(build, kinds):
    rec = describe_part(step_of(build()), build.__name__)
    assert rec["faces_by_kind"] == kinds and rec["valid"] and rec["solids"] == 1


@pytest.mark.parametrize("unit, name, mm", [("INCH", "inch", 25.4), ("M", "metre", 1000.0)])
def test_a_file_in_inch_or_metre_is_read_in_mm(plate_step, unit, name, mm):
    """The unit the file declares is said, and the model is in mm whatever it was written in."""
    rec = describe_part(step_of(plate(), unit), "p")
    assert (rec["unit"], rec["unit_mm"]) == (name, mm)
    assert rec["box"] == pytest.approx([0, 0, 0, 120, 80, 25], abs=1e-6)


def test_the_test_parts_face_names_are_its_face_ids(testpart):
    """AP214 face names (as the test part's STEP writes them) become the faces' ids."""
    got = read_customer_part(catalog.step(), "testpart.step").record
    assert got.named_faces == got.faces == len(testpart.faces)
    assert sorted(got.face_ids) == sorted(lab.id for lab in testpart.labels)
    assert got.box == pytest.approx([0, 0, -40, 200, 200, got.box[5]], abs=1e-6) and got.box[5] > 0


def _two_solids() -> bytes:
    a = cq.Workplane("XY").box(10, 10, 10, centered=False)
    b = cq.Workplane("XY").box(10, 10, 10, centered=False).translate((20, 0, 0))
    return step_of(cq.Workplane().add(cq.Compound.makeCompound([a.val(), b.val()])))


def _a_face_only() -> bytes:
    return step_of(cq.Workplane("XY").rect(10, 10).extrude(5).faces(">Z").val())


@pytest.mark.parametrize(
    "make, says",
    [
        (lambda s: b"G21 G90\nG1 X0 Y0\n", "not a STEP file"),
        (lambda s: s[: len(s) // 2], "truncated"),
        (lambda s: s.replace(b"DATA;", b"DATA;\n#1=(((;", 1), "cannot be read"),
        (lambda s: _two_solids(), "2 solids"),
        (lambda s: _a_face_only(), "no solid"),
        (lambda s: s.replace(b".MILLI.", b".KILO.", 1), "5,000 mm"),
    ],
    ids=["gcode", "truncated", "broken", "two-solids", "a-face", "kilometres"],
)
def test_a_file_that_is_not_one_part_is_refused_with_what_it_holds(plate_step, make, says):
    with pytest.raises((ParameterError, LimitError), match=says):
        describe_part(make(plate_step), "bad.step")


def test_the_limits_are_named():
    with pytest.raises(LimitError) as info:
        describe_part(step_of(plate()), "p", PartLimits(max_faces=10))
    assert info.value.limit == "max_part_faces" and "19 faces" in str(info.value)
    with pytest.raises(LimitError) as info:
        describe_part(b"ISO-10303-21;" + b" " * 2000, "p", PartLimits(max_bytes=1000))
    assert info.value.limit == "max_part_bytes"


def test_a_fresh_process_reads_the_names_and_the_unit(tmp_path):
    """OpenCascade's STEP controller sets its options to their defaults the first time it
    starts: a worker whose first file is a customer's still reads its face names, and a test
    helper's first file is still written in the unit it asks for."""
    import subprocess
    import sys

    (tmp_path / "tp.step").write_bytes(catalog.step())
    names = (
        "import sys; from service.geometry.customer import describe_part; "
        "r = describe_part(open(sys.argv[1], 'rb').read(), 'tp'); print(r['named_faces'], r['faces'])"
    )
    unit = (
        "from service.geometry.customer import describe_part; from tests.helpers.parts import step_of, torus_ring; "
        "print(describe_part(step_of(torus_ring(), 'INCH'), 'r')['unit'])"
    )
    run = [sys.executable, "-c"]
    out = subprocess.run([*run, names, str(tmp_path / "tp.step")], capture_output=True, text=True, timeout=300)
    named, faces = out.stdout.split()
    assert named == faces != "0", out.stdout + out.stderr
    out = subprocess.run([*run, unit], capture_output=True, text=True, timeout=300)
    assert out.stdout.strip() == "inch", out.stdout + out.stderr
