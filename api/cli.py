"""`millcert` — the command line: build and export the part, check a toolpath, serve."""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from api import cmm_cli
from api.params import add_options, flag_of, from_options
from service.check.params import CheckRequest
from service.cmm.params import PlanParams
from service.toolpath.generate.params import ToolpathRequest

if TYPE_CHECKING:
    from service.check.certify import CustomerModel


def _build(args: argparse.Namespace) -> int:
    from cad import catalog as parts
    from cad.errors import CadError

    try:
        files = parts.export_bundle(Path(args.out), args.tool_radius, args.tolerance, args.angle)
    except CadError as exc:
        print(f"millcert build: {exc}", file=sys.stderr)
        return 2
    for f in files:
        print(f)
    return 0


def _check(args: argparse.Namespace) -> int:
    """Check one toolpath (its report folder in --out) or several (one folder each under
    --out); --junit writes the JUnit XML of them all. 0: all certified, 1: some not, 2: a file
    could not be read or checked (it is an error case of the JUnit file too)."""
    import time

    from api.progress import Progress
    from api.rendering import folder_report
    from service.check.certify import certify, write_report_folder
    from service.check.junit import Entry, junit_xml
    from service.errors import MillcertError, ParameterError

    try:
        req = from_options(args, CheckRequest)
        model = _model_of(req.part)
        if model is not None:
            req = dataclasses.replace(req, part=model.doc["id"])
    except OSError as exc:
        print(f"millcert check: --part {req.part}: {exc.strerror}", file=sys.stderr)
        return 2
    except MillcertError as exc:
        said = f"{flag_of(CheckRequest, exc.param)}: {exc.message}" if isinstance(exc, ParameterError) else exc
        print(f"millcert check: {said}", file=sys.stderr)
        return 2
    many = len(args.toolpath) > 1
    entries, code, used = [], 0, set()
    for name in args.toolpath:
        t0 = time.perf_counter()
        problem: dict | None = None
        bar = Progress(Path(name).name, enabled=not args.quiet)
        out = Path(args.out)
        if many:  # one folder per toolpath, named by its file
            stem, k = Path(name).stem, 1
            while stem in used:
                k += 1
                stem = f"{Path(name).stem}-{k}"
            used.add(stem)
            out = out / stem
        made = not out.exists()
        try:
            if bar.tty:  # in a log the first line is the first stage (a refused file's lines come first)
                bar(0.0, "reading the toolpath, building the part")
            out.mkdir(parents=True, exist_ok=True)  # the points are written there as the check goes
            data = Path(name).read_bytes()
            result, report = certify(data, req, out, progress=bar, model=model)
        except (OSError, MillcertError) as exc:
            bar.close()  # the bar's line ends before the problem is told
            problem = _told(name, exc)
            if made and out.is_dir() and not any(out.iterdir()):
                out.rmdir()  # no folder left for a file that was not checked
        bar.close()
        if problem is not None:
            entries.append(Entry(Path(name).name, problem=problem, seconds=time.perf_counter() - t0))
            code = 2
            continue
        about = {"filename": Path(name).name, "upload_sha256": hashlib.sha256(data).hexdigest()}
        files = write_report_folder(result, report, out, about)
        (out / "report.html").write_text(folder_report(report, Path(name).name))
        files.append(out / "report.html")
        s = report["summary"]
        print(
            f"{name if many else 'verdict'}: {report['verdict']}  (band [{report['band']['lower']:g}, "
            f"{report['band']['upper']:g}] mm, {s['evaluated']:,} points: {s['in_band']:,} in band, "
            f"{s['excess']:,} excess, {s['gouge']:,} gouge, {s['unreachable']:,} unreachable, {s['uncut']:,} uncut)"
        )
        for f in report["failing"]["features"]:
            print(f"  fails: {f}")
        for f in files:
            print(f)
        entries.append(Entry(Path(name).name, report, seconds=time.perf_counter() - t0))
        if report["verdict"] != "certified":
            code = max(code, 1)
    if args.junit:
        Path(args.junit).write_text(junit_xml("millcert check", entries))
        print(args.junit)
    return code


def _model_of(part: str | None) -> CustomerModel | None:
    """The customer's part --part names: a STEP file, or the id of a part kept in
    MILLCERT_DATA_DIR (`millcert part add`); None for the test part."""
    from api.settings import get_settings
    from cad.limits import PartLimits
    from service.check.certify import CustomerModel, customer_model
    from service.check.params import TESTPART
    from service.errors import ParameterError
    from service.runtime.parts import Parts
    from service.runtime.storage import Store

    if part in (None, TESTPART):
        return None
    settings = get_settings()
    limits = PartLimits(settings.max_upload_bytes, settings.max_part_faces, settings.max_part_extent_mm)
    if Path(part).is_file():
        return customer_model(part, limits)
    parts = Parts(Store(settings.data_dir, settings.database_url))
    doc = parts.model(part) if len(part) == 32 else None
    if doc is None:
        raise ParameterError(
            "part", f"{part!r} is neither a STEP file nor a part of {settings.data_dir} (millcert part list)"
        )
    return CustomerModel(str(parts.model_file(part, doc["sha256"])), doc)


def _told(name: str, exc: Exception) -> dict:
    """A file that could not be checked, told on stderr (its lines, for a bad file); its problem
    for the JUnit file."""
    from api.problems import issue_json
    from service.errors import LimitError, ParameterError, ParseError
    from service.toolpath.formats.registry import FIXED_BY

    if isinstance(exc, ParseError):
        print(f"millcert check: {name}: {exc.format} is not valid:", file=sys.stderr)
        for issue in exc.issues:
            fixed_by = FIXED_BY.get(issue.code)
            fix = f" (fixed by {flag_of(CheckRequest, fixed_by)})" if fixed_by else ""
            print(f"  {name}:{issue.line}:{issue.column}: {issue.message} [{issue.code}]{fix}", file=sys.stderr)
        return {
            "title": "The toolpath file is not valid",
            "detail": str(exc),
            "errors": [issue_json(i) for i in exc.issues],
        }
    if isinstance(exc, OSError):
        print(f"millcert check: {exc}", file=sys.stderr)
        return {"title": "Unreadable", "detail": str(exc)}
    if isinstance(exc, LimitError) and exc.line is not None:
        print(f"millcert check: {name}:{exc.line}:{exc.column or 1}: {exc} [{exc.limit}]", file=sys.stderr)
        return {"title": "Over a limit", "detail": str(exc), "limit": exc.limit, "line": exc.line}
    if isinstance(exc, ParameterError):
        print(f"millcert check: {name}: {flag_of(CheckRequest, exc.param)}: {exc.message}", file=sys.stderr)
        return {"title": "Invalid parameter", "detail": str(exc), "parameter": exc.param}
    print(f"millcert check: {name}: {exc}", file=sys.stderr)
    return {"title": "Check failed", "detail": str(exc)}


def _toolpath(args: argparse.Namespace) -> int:
    from api.progress import Progress
    from service.errors import MillcertError, ParameterError
    from service.toolpath.formats import registry
    from service.toolpath.generate.files import toolpath_file
    from service.toolpath.generate.params import ToolpathRequest

    bar = Progress(f"technique {getattr(args, 'technique', '')}".strip(), enabled=not args.quiet)
    try:
        req = from_options(args, ToolpathRequest)
        customer = _model_of(req.part)  # a STEP file, or a kept part's id (None: the test part)
        if customer is not None and req.part_tool_radius is not None:
            raise ParameterError("part_tool_radius", "the test part's only: a customer's part is as its model is")
        model = {"file": customer.file, "sha256": customer.doc["sha256"]} if customer else None
        bar(0.0, "building the part")
        data, n = toolpath_file(req.generate_params(), req.format, req.part_tool_radius, progress=bar, model=model)
    except OSError as exc:
        bar.close()
        print(f"millcert toolpath: --part {args.part}: {exc.strerror}", file=sys.stderr)
        return 2
    except MillcertError as exc:
        bar.close()
        print(f"millcert toolpath: {exc}", file=sys.stderr)
        return 2
    bar(1.0, "done")
    bar.close()
    out = Path(args.out or f"technique-{req.technique}.{registry.get(req.format).extension}")
    out.write_bytes(data)
    print(
        f"{out}: technique {req.technique}, {n:,} CL points ({req.reference}), R {req.tool_radius:g} mm, "
        f"Mt {req.chordal:g} mm, hc {req.scallop:g} mm"
    )
    return 0


def _probe_plan(args: argparse.Namespace) -> int:
    import json

    from service.check.admission import prepare
    from service.cmm.dmis import write_program
    from service.cmm.plan import plan_csv, plan_json, probe_plan
    from service.errors import MillcertError
    from service.geometry.nominal import nominal_part

    try:
        req = from_options(args, CheckRequest)
        params = from_options(args, PlanParams)
        path, check = prepare(Path(args.toolpath).read_bytes(), req)
        plan = probe_plan(nominal_part(check.part), path, check.tool_radius, params)
    except (MillcertError, OSError) as exc:
        print(f"millcert probe-plan: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "program.dmi").write_text(write_program(plan, Path(args.toolpath).name))
    (out / "points.csv").write_text(plan_csv(plan))
    (out / "plan.json").write_text(json.dumps(plan_json(plan), indent=2))
    print(f"{out}: {len(plan.points)} points planned, {len(plan.left_out)} left out (their reasons in plan.json)")
    for name in ("program.dmi", "points.csv", "plan.json"):
        print(out / name)
    return 0


def _serve(args: argparse.Namespace) -> int:
    import os

    import uvicorn

    if args.host:
        os.environ["MILLCERT_HOST"] = args.host
    if args.port:
        os.environ["MILLCERT_PORT"] = str(args.port)
    from pydantic import ValidationError

    from api.settings import get_settings

    try:
        settings = get_settings()
    except ValidationError as exc:
        print(f"millcert serve: invalid settings:\n{exc}", file=sys.stderr)
        return 2
    from api.app import is_loopback
    from api.http import GuardedH11Protocol
    from service.errors import StorageError
    from service.runtime import tokens
    from service.runtime.storage import Store

    try:
        has_tokens = tokens.closed(Store(settings.data_dir, settings.database_url))
    except StorageError as exc:
        print(f"millcert serve: the data directory {settings.data_dir}: {exc}", file=sys.stderr)
        return 2
    if not is_loopback(settings.host) and not has_tokens:
        print(
            f"millcert serve: refusing to serve on {settings.host} without API tokens: anyone who reaches the port "
            "could read every report and submit work.\n  Create one first: millcert token create --name NAME "
            "--tenant TENANT --scopes read,submit\n  or serve on 127.0.0.1 (the default).",
            file=sys.stderr,
        )
        return 2
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s[%(process)d]: %(message)s")
    mode = "tokens required" if has_tokens else "open: no tokens, loopback only"
    print(
        f"millcert: serving on http://{settings.host}:{settings.port} ({mode}; data in {settings.data_dir.resolve()})\n"
        "millcert: the page answers now; the workers prepare the part and the kernels (seconds when "
        "`millcert prepare` has run; the log and /readyz say how far)",
        flush=True,
    )
    GuardedH11Protocol.header_timeout_s = settings.header_timeout_s
    GuardedH11Protocol.idle_timeout_s = settings.idle_timeout_s
    uvicorn.run(
        "api.main:app",
        host=settings.host,
        port=settings.port,
        log_level="info",
        http=GuardedH11Protocol,
        timeout_keep_alive=int(max(1, settings.keep_alive_s)),
        limit_concurrency=settings.max_connections,
        backlog=min(4096, settings.max_connections),
    )
    return 0


def _prepare(args: argparse.Namespace) -> int:
    """Compile every kernel into numba's on-disk cache (what a first check would otherwise do)."""
    import time

    from service.runtime.work import compile_kernels

    t0 = time.perf_counter()
    compile_kernels(lambda stage: print(f"millcert prepare: {stage}", flush=True))
    print(f"millcert prepare: every kernel compiled and cached ({time.perf_counter() - t0:.0f} s)")
    return 0


def _token(args: argparse.Namespace) -> int:
    from api.settings import get_settings
    from service.errors import MillcertError
    from service.runtime import tokens
    from service.runtime.storage import Store

    try:
        settings = get_settings()
        store = Store(settings.data_dir, settings.database_url)
        if args.token_command == "create":
            scopes = tuple(s.strip() for s in args.scopes.split(",") if s.strip())
            token, secret = tokens.create_token(store, args.name, args.tenant, scopes)
            print(f"token {token.id} ({token.name}, tenant {token.tenant}, scopes {','.join(token.scopes)}):")
            print(secret)
            print("(shown once: it is stored hashed)", file=sys.stderr)
        elif args.token_command == "list":
            for t in tokens.list_tokens(store):
                state = "revoked" if t.revoked else "active"
                print(f"{t.id}  {state:7}  {t.tenant:20}  {','.join(t.scopes):18}  {t.name}")
        else:
            if not tokens.revoke_token(store, args.id):
                print(f"millcert token revoke: no active token {args.id}", file=sys.stderr)
                return 2
            print(f"token {args.id} revoked")
    except MillcertError as exc:
        print(f"millcert token: {exc}", file=sys.stderr)
        return 2
    return 0


def _part(args: argparse.Namespace) -> int:
    """Customer parts kept in MILLCERT_DATA_DIR (the tenant of the command line: open mode's
    ""): add a STEP file (its description printed), list, show, delete."""
    import json

    from api.settings import get_settings
    from cad.limits import PartLimits
    from service.errors import LimitError, MillcertError
    from service.runtime.parts import Parts
    from service.runtime.storage import Store

    try:
        settings = get_settings()
        parts = Parts(Store(settings.data_dir, settings.database_url))
        if args.part_command == "add":
            from service.geometry.customer import describe_part

            path = Path(args.file)
            limits = PartLimits(settings.max_upload_bytes, settings.max_part_faces, settings.max_part_extent_mm)
            size = path.stat().st_size
            if size > limits.max_bytes:  # refused before it is read
                over = f"the file is {size:,} bytes, over the limit of {limits.max_bytes:,}"
                raise LimitError("max_part_bytes", over)
            data = path.read_bytes()
            record = describe_part(data, args.name or path.name, limits)
            staged = parts.stage()
            (staged / "upload.bin").write_bytes(data)
            (staged / "part.json").write_text(json.dumps(record))
            doc, new = parts.create_staged("", staged)
            record = parts.record(doc["id"])
            kinds = ", ".join(f"{k} {n}" for k, n in record["faces_by_kind"].items())
            x0, y0, z0, x1, y1, z1 = record["box"]
            print(f"part {doc['id']} ({record['name']}){'' if new else ', added before'}")
            print(f"  unit {record['unit']} (kept in mm); box {x1 - x0:.3f} x {y1 - y0:.3f} x {z1 - z0:.3f} mm")
            print(f"  {record['faces']} faces: {kinds}; {record['solids']} solid, valid: {record['valid']}")
            for w in record["warnings"]:
                print(f"  warning: {w}")
        elif args.part_command == "list":
            for doc in parts.listing():
                print(f"{doc['id']}  {doc['bytes']:>10,} bytes  {doc['name']}")
        elif args.part_command == "show":
            if parts.get(args.id) is None:
                print(f"millcert part show: no part {args.id}", file=sys.stderr)
                return 2
            print(json.dumps(parts.record(args.id), indent=1))
        else:
            if not parts.delete(args.id):
                print(f"millcert part delete: no part {args.id}", file=sys.stderr)
                return 2
            print(f"part {args.id} deleted")
    except OSError as exc:
        print(f"millcert part: {args.file if args.part_command == 'add' else ''}: {exc.strerror}", file=sys.stderr)
        return 2
    except MillcertError as exc:
        print(f"millcert part: {exc}", file=sys.stderr)
        return 2
    return 0


def _compare(args: argparse.Namespace) -> int:
    """Report folder b against report folder a (millcert check's): the counts, the features that
    changed, the largest changes with their lines; compare.json and compare.png in --out. 0: no
    point changed, 1: some did, 2: the folders cannot be compared."""
    import json

    from service.check.compare import compare
    from service.errors import MillcertError

    a, b = Path(args.a), Path(args.b)
    for folder in (a, b):
        if not (folder / "report.json").is_file() or not (folder / "points.parquet").is_file():
            print(f"millcert compare: {folder}: not a report folder (millcert check --out)", file=sys.stderr)
            return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        doc = compare(a, b, {"folder": str(a)}, {"folder": str(b)}, args.threshold, out / "compare.png")
    except MillcertError as exc:
        print(f"millcert compare: {exc}", file=sys.stderr)
        return 2
    (out / "compare.json").write_text(json.dumps(doc, indent=1))
    n = doc["points"]
    print(f"a {a}: {doc['a']['verdict']}; b {b}: {doc['b']['verdict']}")
    print(f"{n['changed']:,} of {n['compared']:,} points changed (status, or |Δe| > {args.threshold:g} mm): "
          f"{n['worse']:,} worse, {n['better']:,} better; largest |Δe| {n['largest_delta']:.4f} mm")  # fmt: skip
    for f in doc["features"]:
        if f["changed_points"] or f["a"] != f["b"]:
            print(
                f"  {f['feature']}: {f['a']} -> {f['b']}, {f['changed_points']:,} changed, {f['worse_points']:,} worse"
            )
    for p in doc["largest_changes"][:5]:
        e = ["—" if s["e"] is None else f"{s['e']:.4f}" for s in (p["a"], p["b"])]
        print(f"  ({p['x']:g}, {p['y']:g}) {p['face']}: e {e[0]} -> {e[1]} mm "
              f"(line {p['a']['toolpath_line']} -> {p['b']['toolpath_line']})")  # fmt: skip
    print(out / "compare.json")
    print(out / "compare.png")
    return 1 if n["changed"] else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="millcert", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build the test part and write STEP, STL, feature map and picture")
    b.add_argument("--tool-radius", type=float, default=5.0, help="ball-end tool radius R, mm (default 5)")
    b.add_argument("--out", default="out", help="output folder (default ./out)")
    b.add_argument("--tolerance", type=float, default=0.01, help="STL chordal tolerance, mm")
    b.add_argument("--angle", type=float, default=5.0, help="STL angular tolerance, degrees")
    b.set_defaults(func=_build)
    c = sub.add_parser("check", help="check a toolpath file against the test part and write the report folder")
    c.add_argument("toolpath", nargs="+", help="G-code, Heidenhain, APT CLDATA, JSON or CSV CL points (one or more)")
    c.add_argument(
        "--out",
        default="report",
        help="report folder (default ./report; with several toolpaths, one folder each in it)",
    )
    c.add_argument("--junit", metavar="FILE", help="also write the JUnit XML of the check(s), for a CI gate")
    c.add_argument("--quiet", action="store_true", help="no progress on stderr")
    add_options(c, CheckRequest)
    c.set_defaults(func=_check)
    t = sub.add_parser(
        "toolpath", help="generate a reference toolpath on the test part (the paper's techniques a and b)"
    )
    t.add_argument("--out", help="output file (default technique-<a|b>.<ext>)")
    add_options(t, ToolpathRequest)
    t.add_argument(
        "--flat",
        dest="curvature_aware",
        action="store_false",
        help="technique a: the flat step-over everywhere (same as --no-curvature-aware)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress on stderr")
    t.set_defaults(func=_toolpath)
    cm = sub.add_parser("compare", help="compare two report folders (post v1 against v2), point by point")
    cm.add_argument("a", help="the report folder compared against (millcert check --out)")
    cm.add_argument("b", help="the report folder compared")
    cm.add_argument("--threshold", type=float, default=0.001, help="|Δe| (mm) over which a point has changed")
    cm.add_argument("--out", default="compare", help="output folder (default ./compare)")
    cm.set_defaults(func=_compare)
    s = sub.add_parser("serve", help="run the web service (settings from MILLCERT_* variables)")
    s.add_argument("--host", help="default 127.0.0.1 (MILLCERT_HOST)")
    s.add_argument("--port", type=int, help="default 8000 (MILLCERT_PORT)")
    s.set_defaults(func=_serve)
    pp = sub.add_parser("probe-plan", help="a CMM probe plan (DMIS and CSV) from a toolpath's CL points")
    pp.add_argument("toolpath", help="the toolpath the part was machined with")
    pp.add_argument("--out", default="probe-plan", help="output folder (default ./probe-plan)")
    add_options(pp, CheckRequest, skip=cmm_cli.PLAN_SKIP)
    add_options(pp, PlanParams)
    pp.set_defaults(func=_probe_plan)
    cmm_cli.add_commands(sub)
    w = sub.add_parser(
        "prepare", help="compile the numeric kernels into their cache (minutes, once per machine and version)"
    )
    w.set_defaults(func=_prepare)
    k = sub.add_parser("token", help="API tokens: create, list, revoke (in MILLCERT_DATA_DIR's database)")
    ks = k.add_subparsers(dest="token_command", required=True)
    kc = ks.add_parser("create", help="a new token, printed once")
    kc.add_argument("--name", required=True, help="who or what uses it")
    kc.add_argument("--tenant", required=True, help="whose reports it reaches")
    kc.add_argument("--scopes", default="read,submit", help="read, submit, admin (default read,submit)")
    ks.add_parser("list", help="every token, without its secret")
    kr = ks.add_parser("revoke", help="a token no longer valid")
    kr.add_argument("id", help="the token's id (from list)")
    k.set_defaults(func=_token)
    q = sub.add_parser("part", help="customer parts (STEP) kept in MILLCERT_DATA_DIR: add, list, show, delete")
    qs = q.add_subparsers(dest="part_command", required=True)
    qa = qs.add_parser("add", help="add a STEP file (AP203, AP214, AP242) and print what it holds")
    qa.add_argument("file", help="the STEP file")
    qa.add_argument("--name", help="the part's name (default: the file's)")
    qs.add_parser("list", help="every part kept")
    qh = qs.add_parser("show", help="a part's record (JSON): unit, box, faces by kind and their ids")
    qh.add_argument("id", help="the part's id (from add or list)")
    qd = qs.add_parser("delete", help="delete a part")
    qd.add_argument("id", help="the part's id")
    q.set_defaults(func=_part)
    args = parser.parse_args(argv)
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    sys.exit(main())
