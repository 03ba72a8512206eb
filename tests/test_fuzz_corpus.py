"""Issue #23 item 5: the bad-input corpus (:mod:`fuzz_corpus`) through every command that
reads each kind, in-process (``nrp_core.cli.main``).

For each run: exit 2 with exactly one ``error:`` line, or exit 0 with a ``warning:`` line
(an input that was repaired) or, for an input that is fine (``valid``), a clean exit 0;
never exit 1, "internal failure" or a traceback; nothing left in the output folder after a
refusal and no temporary file after a success; the input files unchanged; each run under
60 s. The last test prints the counts per class (refused, warned, accepted, crashed,
silent, hung) to the test log and fails on any crash, silent result or hang.
"""

from __future__ import annotations

import collections
import csv
import hashlib
import json
import signal
import time
from pathlib import Path

import fuzz_corpus as fc
import numpy as np
import pytest

from nrp_core import input_files
from nrp_core.cli import main
from nrp_core.maps import Map
from nrp_core.mesh.io import save_mesh

pytestmark = pytest.mark.slow

RUN_LIMIT_S = 60


class Hung(BaseException):
    """Raised by the alarm when one run passes :data:`RUN_LIMIT_S` (not an Exception: the CLI cannot swallow it)."""


# ------------------------------------------------------------------------------ base inputs
@pytest.fixture(scope="module")
def base(tmp_path_factory) -> dict[str, Path]:
    """The good inputs a bad one is combined with: ``a``, ``b`` (162-vertex spheres), ``half``
    (a ~110-vertex piece of ``b``), ``map`` (identity a -> b), ``field`` (162, 3), ``model``
    (a small random diffusion model onto a 162-vertex reference = ``b``)."""
    from test_learn import SPEC, random_model

    from nrp_core.learn.architectures import diffusion_net

    d = tmp_path_factory.mktemp("fuzz_base")
    V, F = fc.sphere()
    n = len(V)
    save_mesh(d / "a.ply", V, F)
    save_mesh(d / "b.ply", 2.0 * V, F)
    save_mesh(d / "half.ply", *fc.half_sphere())
    Map(np.arange(n), np.ones(n)).save(d / "map.npz")
    np.save(d / "field.npy", np.ones((n, 3)))
    model = random_model(diffusion_net(SPEC.n_inputs, n, width=8, n_blocks=1, head=8), n, np.random.default_rng(0))
    model.save(d / "model.npz")
    return {
        "dir": d,
        "a": d / "a.ply",
        "b": d / "b.ply",
        "half": d / "half.ply",
        "map": d / "map.npz",
        "field": d / "field.npy",
        "model": d / "model.npz",
        "n": n,
    }


@pytest.fixture(scope="module")
def tally() -> collections.Counter:
    """(kind, class) -> runs, filled by every run of this module."""
    return collections.Counter()


# ------------------------------------------------------------------------------ running
def _snapshot(folder: Path, skip: Path | None = None) -> dict[str, str]:
    out = {}
    for p in sorted(folder.rglob("*")):
        if skip is not None and (p == skip or skip in p.parents):
            continue
        if p.is_symlink() or not p.is_file():
            out[str(p.relative_to(folder))] = "special"
            continue
        h = hashlib.sha1()
        with open(p, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        out[str(p.relative_to(folder))] = h.hexdigest()
    return out


def _alarm(signum, frame):
    raise Hung()


def run_cli(argv: list, capsys) -> tuple[int | None, str, str, float]:
    """``nrp ARGV`` in-process with a :data:`RUN_LIMIT_S` alarm: ``(exit code or None when hung, stdout, stderr, seconds)``."""
    capsys.readouterr()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, RUN_LIMIT_S)
    t0 = time.perf_counter()
    try:
        code: int | None = main(["--quiet", *[str(a) for a in argv]])
    except SystemExit as exc:
        code = int(exc.code) if exc.code is not None else 0
    except Hung:
        code = None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    out, err = capsys.readouterr()
    return code, out, err, time.perf_counter() - t0


def classify(code: int | None, out: str, err: str, valid: bool, ok_codes=(0,), rows: bool = False) -> str:
    """``refused`` | ``warned`` | ``accepted`` (a valid input, clean exit 0) | ``crashed`` | ``silent`` | ``hung``.
    ``rows``: a manifest command, where exit 3 means "ran, the bad rows are error rows" (a refusal per row)."""
    if code is None:
        return "hung"
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    if "Traceback" in err or "Traceback" in out or "internal failure" in err:
        return "crashed"
    if code == 2:
        return "refused" if len(errors) == 1 else "crashed"
    if rows and code == 3 and not errors:
        return "refused"
    if code in ok_codes and not errors:
        if any(ln.startswith("warning:") for ln in err.splitlines()):
            return "warned"
        return "accepted" if valid else "silent"
    return "crashed"


def check_run(
    case: fc.Case,
    argv: list,
    folder: Path,
    out_dir: Path,
    capsys,
    tally,
    monkeypatch,
    label: str,
    ok_codes=(0,),
    rows: bool = False,
) -> str:
    """Run, classify, assert the contract; returns the class."""
    out_dir.mkdir(exist_ok=True)
    if case.patch == "unreadable":  # tests run as root, where chmod 0 does not stop reading
        real = input_files.os.access
        monkeypatch.setattr(
            input_files.os, "access", lambda p, mode, **k: False if Path(p).name == "secret.ply" else real(p, mode, **k)
        )
    before = _snapshot(folder, skip=out_dir)
    code, out, err, seconds = run_cli(argv, capsys)
    kind = classify(code, out, err, case.valid, ok_codes, rows)
    tally[(case.kind, kind)] += 1
    tally[("runs", "all")] += 1
    where = f"{case.kind}:{case.name} via {label}"
    assert kind not in ("crashed", "silent", "hung"), f"{where}: {kind}, exit {code}\n{err[-2000:]}"
    assert seconds < RUN_LIMIT_S, f"{where}: took {seconds:.1f} s"
    assert _snapshot(folder, skip=out_dir) == before, f"{where}: an input file changed"
    left = [p.name for p in out_dir.rglob("*")]
    if code == 2:
        assert not left, f"{where}: refused but left {left}"
    assert not [n for n in left if ".tmp" in n], f"{where}: temporary files left: {left}"
    return kind


# ------------------------------------------------------------------------------ mesh inputs
MESH_CASES = fc.mesh_cases()
#: format variants of a geometry case only go through the cheap commands; the canonical
#: format (PLY ascii) and every raw or path case through all of them
EXPENSIVE = {"match", "match_partial_target", "parts_target", "parts_query", "puzzle", "predict"}


def _mesh_commands(base, m: Path, n: int, folder: Path, out: Path) -> dict[str, list]:
    """command label -> argv with the mesh under test ``m`` (``n`` vertices) in each role."""
    zeros = folder / "_zeros_to_mesh.npz"
    if not zeros.exists():
        Map(np.zeros(10, np.int64), np.ones(10)).save(zeros)  # 10 source vertices -> vertex 0 of m
        Map(np.zeros(base["n"], np.int64), np.ones(base["n"])).save(folder / "_b_to_mesh.npz")
        Map(np.zeros(max(n, 1), np.int64), np.ones(max(n, 1))).save(folder / "_mesh_to_b.npz")
        np.save(folder / "_field_n.npy", np.ones((max(n, 1), 3)))
    return {
        "info": ["info", m],
        "match": ["match", m, base["b"], "--k", "20", "-o", out / "m.npz"],
        "match_partial_target": ["match", base["half"], m, "--mode", "partial", "--k", "20", "-o", out / "m.npz"],
        "evaluate_target": ["evaluate", zeros, zeros, m],
        "transfer_source": [
            "transfer",
            folder / "_b_to_mesh.npz",
            m,
            base["b"],
            "--field",
            folder / "_field_n.npy",
            "-o",
            out / "f.npy",
        ],
        "deform_source": ["deform", folder / "_mesh_to_b.npz", m, base["b"], "-o", out / "r.json"],
        "parts_target": ["parts", base["half"], m, "-k", "1", "-o", out / "p.npz"],
        "parts_query": ["parts", m, base["b"], "-k", "1", "-o", out / "p.npz"],
        "puzzle": ["puzzle", m, base["half"], "-o", out / "pz"],
        "predict": ["predict", base["model"], m, "-o", out / "p.npz"],
    }


MESH_COMMANDS = (
    "info",
    "match",
    "match_partial_target",
    "evaluate_target",
    "transfer_source",
    "deform_source",
    "parts_target",
    "parts_query",
    "puzzle",
    "predict",
)


def _mesh_params():
    for case in MESH_CASES:
        fmt = case.name.split("/")[0]
        geometric = fmt in fc.WRITERS and case.name.split("/")[1] in GEOMETRY_NAMES
        for cmd in MESH_COMMANDS:
            if cmd in EXPENSIVE and geometric and fmt != "ply_ascii":
                continue
            yield pytest.param(case, cmd, id=f"{case.name}-{cmd}")


GEOMETRY_NAMES = set(fc.geometry_cases())


@pytest.mark.parametrize("case,cmd", list(_mesh_params()))
def test_mesh_input(case, cmd, base, tmp_path, capsys, tally, monkeypatch):
    m = case.build(tmp_path)
    argv = _mesh_commands(base, m, case.n_vertices, tmp_path, tmp_path / "out")[cmd]
    check_run(case, argv, tmp_path, tmp_path / "out", capsys, tally, monkeypatch, cmd)


@pytest.fixture(scope="module")
def batch_of_meshes(base, tmp_path_factory):
    """One ``nrp batch`` manifest: a row per mesh case (source = the case, target = ``b``) and a
    learned row per model case (source = ``a``, target = the model): ``(folder, manifest, [(row id, case, path)])``."""
    d = tmp_path_factory.mktemp("fuzz_batch")
    rows = []
    for i, case in enumerate(MESH_CASES):
        fmt, _, what = case.name.partition("/")
        if case.patch or case.name == "ply_binary/2M_faces_real" or (what in GEOMETRY_NAMES and fmt != "ply_ascii"):
            continue  # the format variants of a geometry case are loader tests, run by the cheap commands
        sub = d / f"c{i:03d}"
        sub.mkdir()
        rows.append((f"c{i:03d}", case, case.build(sub)))
    lines = [
        {"id": rid, "source": str(p), "target": str(base["b"]), "mode": "full", "options": {"k_final": 20}}
        for rid, _, p in rows
    ]
    for i, case in enumerate(fc.model_cases(base["model"])):  # learned rows: a scan against each bad model
        sub = d / f"m{i:03d}"
        sub.mkdir()
        rows.append((f"m{i:03d}", case, case.build(sub)))
        lines.append({"id": f"m{i:03d}", "source": str(base["a"]), "target": str(rows[-1][2]), "mode": "learned"})
    manifest = d / "manifest.jsonl"
    manifest.write_text("".join(json.dumps(row) + "\n" for row in lines))
    return d, manifest, rows


def test_mesh_and_model_inputs_as_batch_rows(batch_of_meshes, capsys, tally):
    """Every mesh case and every model case as a batch row: the batch finishes (exit 0 or 3), each row is done or an
    error row with a message that is not an internal failure; the run leaves no temp file."""
    d, manifest, rows = batch_of_meshes
    out = d / "out"
    code, o, err, seconds = run_cli(["batch", manifest, "-o", out, "--workers", "1"], capsys)
    assert code in (0, 3), err[-3000:]
    with open(out / "summary.csv", newline="") as fh:
        summary = {r["job_id"]: r for r in csv.DictReader(fh)}
    bad = []
    for rid, case, _ in rows:
        r = summary.get(rid)
        status = (r or {}).get("status", "missing")
        msg = (r or {}).get("message", "")
        if status == "missing" or "internal" in msg or "Traceback" in msg:
            bad.append((case.name, status, msg))
            tally[(case.kind, "crashed")] += 1
        elif status == "ok":  # a repaired input says so in its row's message
            if msg.startswith("repaired:"):
                tally[(case.kind, "warned")] += 1
            elif case.valid:
                tally[(case.kind, "accepted")] += 1
            else:
                bad.append((case.name, "silent", msg))
                tally[(case.kind, "silent")] += 1
        else:
            tally[(case.kind, "refused")] += 1
        tally[("runs", "all")] += 1
    assert not bad, bad[:20]
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]


# ------------------------------------------------------------------ map, gt, field, model inputs
def _map_commands(base, bad: Path, out: Path) -> dict[str, list]:
    a, b = base["a"], base["b"]
    return {
        "evaluate": ["evaluate", bad, base["map"], b],
        "transfer": ["transfer", bad, a, b, "--field", base["field"], "-o", out / "f.npy"],
        "transfer_soft": ["transfer", bad, a, b, "--field", base["field"], "--precision", "soft", "-o", out / "f.npy"],
        "transfer_offsets": ["transfer", bad, a, b, "--field", base["field"], "--offsets", "-o", out / "f.npy"],
        "deform": ["deform", bad, a, b, "-o", out / "r.json"],
        "deform_ply": ["deform", bad, a, b, "-o", out / "r.json", "--ply", out / "r.ply"],
    }


def _gt_commands(base, bad: Path, out: Path) -> dict[str, list]:
    return {
        "evaluate": ["evaluate", base["map"], bad, base["b"], "-o", out / "e.json"],
        "evaluate_sym": ["evaluate", base["map"], base["map"], base["b"], "--sym", bad],
    }


def _field_commands(base, bad: Path, out: Path) -> dict[str, list]:
    a, b, m = base["a"], base["b"], base["map"]
    return {
        "transfer": ["transfer", m, a, b, "--field", bad, "-o", out / "f.npy"],
        "transfer_vertex": ["transfer", m, a, b, "--field", bad, "--precision", "vertex", "-o", out / "f.npy"],
        "transfer_offsets": ["transfer", m, a, b, "--field", bad, "--offsets", "-o", out / "f.npy"],
    }


def _model_commands(base, bad: Path, out: Path) -> dict[str, list]:
    return {
        "predict": ["predict", bad, base["a"], "-o", out / "p.npz"],
        "predict_refine": ["predict", bad, base["a"], "--refine", base["b"], "-o", out / "p.npz"],
    }


def _manifest_commands(base, bad: Path, out: Path) -> dict[str, list]:
    return {
        "batch": ["batch", bad, "-o", out / "batch", "--workers", "1"],
        "deform-batch": ["deform-batch", bad, "-o", out / "r.json"],
    }


FILE_KINDS = {
    "map": (lambda base: fc.map_cases("map"), _map_commands),
    "gt": (lambda base: fc.map_cases("gt"), _gt_commands),
    "field": (lambda base: fc.field_cases(), _field_commands),
    "model": (None, _model_commands),
    "manifest": (None, _manifest_commands),
}


def _file_params():
    import tempfile

    with tempfile.TemporaryDirectory() as d:  # only the case names and commands are needed here
        fake = {k: Path(d) / k for k in ("a", "b", "map", "field", "model", "dir", "half")}
        for kind, (maker, commands) in FILE_KINDS.items():
            cases = (
                maker(fake)
                if maker
                else fc.model_cases(fake["model"])
                if kind == "model"
                else fc.manifest_cases(Path(d))
            )
            for case in cases:
                for cmd in commands(fake, Path(d), Path(d)):
                    yield pytest.param(kind, case.name, cmd, id=f"{kind}:{case.name}-{cmd}")


def _find_case(base, kind: str, name: str) -> fc.Case:
    maker, _ = FILE_KINDS[kind]
    cases = (
        maker(base) if maker else fc.model_cases(base["model"]) if kind == "model" else fc.manifest_cases(base["dir"])
    )
    return next(c for c in cases if c.name == name)


@pytest.mark.parametrize("kind,name,cmd", list(_file_params()))
def test_file_input(kind, name, cmd, base, tmp_path, capsys, tally, monkeypatch):
    case = _find_case(base, kind, name)
    bad = case.build(tmp_path)
    out = tmp_path / "out"
    argv = FILE_KINDS[kind][1](base, bad, out)[cmd]
    check_run(case, argv, tmp_path, out, capsys, tally, monkeypatch, cmd, rows=kind == "manifest")


# ------------------------------------------------------------------ numeric options and output paths
def _option_argv(base, cmd: str, option: str, value: str, out: Path) -> list:
    a, b, half, m = base["a"], base["b"], base["half"], base["map"]
    head = {
        "match": ["match", a, b, "-o", out / "m.npz"],
        "deform": ["deform", m, a, b, "-o", out / "r.json"],
        "parts": ["parts", half, b, "-o", out / "p.npz"] + ([] if option == "-k" else ["-k", "1"]),
        "puzzle": ["puzzle", half, b, "-o", out / "pz"],
        "predict": ["predict", base["model"], a, "-o", out / "p.npz"],
        "batch": ["batch", "--reference", b, "--folder", base["dir"] / "nothing", "-o", out / "batch"],
        "deform-batch": ["deform-batch", base["dir"] / "nothing.csv", "-o", out / "r.json"],
    }[cmd]
    return head + [f"{option}={value}"]


OPTION_PARAMS = [
    pytest.param(cmd, opt, val, id=f"{cmd}{opt}={val}")
    for cmd, opts in fc.NUMERIC_OPTIONS.items()
    for opt in opts
    for val in fc.OPTION_VALUES
]


@pytest.mark.parametrize("cmd,option,value", OPTION_PARAMS)
def test_numeric_option(cmd, option, value, base, tmp_path, capsys, tally, monkeypatch):
    """A value in range is a valid input (a clean exit 0, or 3 for a deform out of tolerance)."""
    case = fc.Case("option", f"{cmd}{option}={value}", lambda f: f, valid=True)
    check_run(
        case,
        _option_argv(base, cmd, option, value, tmp_path / "out"),
        tmp_path,
        tmp_path / "out",
        capsys,
        tally,
        monkeypatch,
        cmd,
        ok_codes=(0, 3),
    )


def _output_argv(base, cmd: str, target) -> list:
    a, b, m, f = base["a"], base["b"], base["map"], base["field"]
    return {
        "match": ["match", a, b, "--k", "20", "-o", target],
        "parts": ["parts", base["half"], b, "-k", "1", "-o", target],
        "predict": ["predict", base["model"], a, "-o", target],
        "deform": ["deform", m, a, b, "-o", target],
        "transfer": ["transfer", m, a, b, "--field", f, "-o", target],
        "evaluate -o": ["evaluate", m, m, b, "-o", target],
        "evaluate --plot": ["evaluate", m, m, b, "--plot", target],
        "puzzle": ["puzzle", base["half"], b, "-o", target],
    }[cmd]


OUTPUT_PARAMS = [
    pytest.param(cmd, name, id=f"{cmd}:{name}")
    for cmd in ("match", "parts", "predict", "deform", "transfer", "evaluate -o", "evaluate --plot", "puzzle")
    for name in fc.output_cases()
    if not (cmd == "puzzle" and name in ("no_extension", "wrong_extension", "folder_given"))
]


@pytest.mark.parametrize("cmd,name", OUTPUT_PARAMS)
def test_output_path(cmd, name, base, tmp_path, capsys, tally, monkeypatch):
    import nrp_core.cli_checks as cc

    work = tmp_path / "out"
    work.mkdir()
    target = fc.output_cases()[name](work)
    if name == "read_only_folder":  # root writes anywhere: stand in for a folder nobody may write
        real = cc._can_write_in
        monkeypatch.setattr(cc, "_can_write_in", lambda folder: Path(folder).name != "ro" and real(folder))
    case = fc.Case("output", f"{cmd}:{name}", lambda f: f)
    before = _snapshot(work)
    code, out, err, seconds = run_cli(_output_argv(base, cmd, target), capsys)
    kind = classify(code, out, err, False)
    tally[("output", kind)] += 1
    tally[("runs", "all")] += 1
    assert kind == "refused", f"output:{case.name}: {kind}, exit {code}\n{err[-1500:]}"
    assert _snapshot(work) == before, f"output:{case.name}: files were left"


# ------------------------------------------------------------------ the counts
def test_corpus_summary(tally, capsys):
    """Counts per input kind and class, written to the test log; the corpus holds at least 300 inputs."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d)
        n_inputs = (
            len(MESH_CASES)
            + len(fc.map_cases("map"))
            + len(fc.map_cases("gt"))
            + len(fc.field_cases())
            + len(fc.model_cases(p / "m.npz"))
            + len(fc.manifest_cases(p))
            + len(OPTION_PARAMS)
            + len(fc.output_cases())
        )
    if not tally[("runs", "all")]:
        pytest.skip("the counts need the whole module (run without -k)")
    classes = ("refused", "warned", "accepted", "crashed", "silent", "hung")
    kinds = sorted({k for k, _ in tally if k != "runs"})
    lines = [f"fuzz corpus: {n_inputs} inputs, {tally[('runs', 'all')]} runs"]
    for k in kinds:
        lines.append(f"  {k:9s} " + "  ".join(f"{c} {tally[(k, c)]}" for c in classes))
    lines.append("  total     " + "  ".join(f"{c} {sum(tally[(k, c)] for k in kinds)}" for c in classes))
    with capsys.disabled():  # into the test log, whatever the capture mode
        print("\n" + "\n".join(lines))
    assert n_inputs >= 300
    assert all(sum(tally[(k, c)] for k in kinds) == 0 for c in ("crashed", "silent", "hung"))
