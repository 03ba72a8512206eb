"""``nrp batch``: manifests, identical results to the single-pair matcher, error rows for bad
inputs, resumability after SIGKILL, dead local workers, and a real Dask cluster on localhost.

All jobs use small icospheres (162 vertices) deformed by different scalings and bumps, with
small solver options, so each match takes a fraction of a second.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from nrp_core.batch import folder_jobs, read_manifest, read_summary, run_batch
from nrp_core.batch.worker import run_job
from nrp_core.errors import NRPInputError
from nrp_core.maps import Map

REPO = Path(__file__).resolve().parents[1]
OPTS = {"k_final": 20, "n_samples": 100, "k_init": 10}


def _meshes(folder: Path, n: int, subdiv: int = 2) -> list[Path]:
    """``n`` PLY files: an icosphere scaled anisotropically and bent by smooth random bumps.

    The bumps break the ellipsoid's symmetries: on an exactly symmetric shape several maps
    are equally good and rounding (e.g. BLAS thread counts) may pick a different one.
    """
    import trimesh

    from nrp_core.mesh.io import save_mesh

    m = trimesh.creation.icosphere(subdivisions=subdiv)
    V0, F = np.asarray(m.vertices), np.asarray(m.faces)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        rng = np.random.default_rng(100 + i)
        d, ph = rng.normal(size=(3, 3)), 6.0 * rng.random(3)
        V = V0 * (1.0 + 0.25 * rng.random(3)) * (1.0 + 0.05 * np.sin(V0 @ d.T + ph).sum(1, keepdims=True))
        p = folder / f"s{i:02d}.ply"
        save_mesh(p, V, F)
        paths.append(p)
    return paths


def _jsonl(path: Path, rows: list[dict]) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def _direct(source: str, target: str, mode: str = "full", options: dict | None = None) -> Map:
    """What 'nrp match' computes for the pair: load both, match_shapes with the same options."""
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    return match_shapes(load_shape(source), load_shape(target), mode, **(options or {}))


def test_manifest_formats(tmp_path):
    (tmp_path / "a.ply").write_text("x")
    (tmp_path / "sub").mkdir()
    csv_txt = (
        'source,target,mode,options\n# a comment\n\na.ply,sub/b.ply,full,"{""k_final"": 30}"\n'
        "a.ply,sub/b.ply,partial,\nonly_source.ply,,,\na.ply,b.ply,sideways,\n"
    )
    (tmp_path / "m.csv").write_text(csv_txt)
    jobs = read_manifest(tmp_path / "m.csv", options={"n_samples": 50})
    assert [j.job_id for j in jobs] == ["a__b", "a__b-2", "line6", "a__b-3"]
    assert jobs[0].source == str((tmp_path / "a.ply").resolve()) and jobs[0].target == str(
        (tmp_path / "sub" / "b.ply").resolve()
    )
    assert jobs[0].mode == "full" and jobs[0].options == {"n_samples": 50, "k_final": 30}
    assert jobs[1].mode == "partial" and not jobs[1].problem
    assert "no target" in jobs[2].problem and "line 6" in jobs[2].problem and "Fix" in jobs[2].problem
    assert "unknown mode" in jobs[3].problem
    # header-less, tab separated (like FAUST's test_pairs.txt with paths)
    (tmp_path / "p.txt").write_text("x.off\ty.off\nx.off\tz.off\tfull\n")
    jobs = read_manifest(tmp_path / "p.txt")
    assert [(Path(j.source).name, Path(j.target).name, j.mode) for j in jobs] == [
        ("x.off", "y.off", "auto"),
        ("x.off", "z.off", "full"),
    ]
    # JSON lines with the model/scan vocabulary: the scan is the source
    _jsonl(
        tmp_path / "m.jsonl",
        [
            {"model": "ref.ply", "scan": "s1.ply", "mode": "partial", "id": "first scan"},
            {"source": "s2.ply", "target": "ref.ply", "options": {"k_final": 40}},
        ],
    )
    (tmp_path / "m.jsonl").write_text((tmp_path / "m.jsonl").read_text() + "{not json\n[1, 2]\n")
    jobs = read_manifest(tmp_path / "m.jsonl")
    assert jobs[0].job_id == "first_scan" and jobs[0].source.endswith("s1.ply") and jobs[0].target.endswith("ref.ply")
    assert jobs[1].options == {"k_final": 40}
    assert "not valid JSON" in jobs[2].problem and "expected a JSON object" in jobs[3].problem
    with pytest.raises(NRPInputError, match="no such file"):
        read_manifest(tmp_path / "nope.csv")
    (tmp_path / "empty.csv").write_text("# nothing\n")
    with pytest.raises(NRPInputError, match="no jobs"):
        read_manifest(tmp_path / "empty.csv")


def test_folder_jobs(tmp_path):
    scans = tmp_path / "scans"
    scans.mkdir()
    for name in ("b.ply", "a.obj", "notes.txt", "ref.ply"):
        (scans / name).write_text("x")
    jobs = folder_jobs(scans / "ref.ply", scans, mode="partial")
    assert [j.job_id for j in jobs] == ["a__ref", "b__ref"]  # sorted, reference and non-meshes skipped
    assert all(j.target == str((scans / "ref.ply").resolve()) and j.mode == "partial" for j in jobs)
    with pytest.raises(NRPInputError, match="no mesh files"):
        folder_jobs(scans / "ref.ply", scans, pattern="*.stl")


@pytest.mark.slow
def test_local_batch_equals_single_matches_and_resumes(tmp_path):
    paths = _meshes(tmp_path / "in", 4)
    rows = [
        {"source": str(paths[i]), "target": str(paths[(i + 1) % 4]), "mode": "full", "options": OPTS} for i in range(4)
    ]
    jobs = read_manifest(_jsonl(tmp_path / "m.jsonl", rows))
    out = tmp_path / "out"
    rep = run_batch(jobs, out, workers=2, progress=False)
    assert (rep["ok"], rep["errors"], rep["ran"], rep["reused"]) == (4, 0, 4, 0)
    summary = read_summary(out / "summary.csv")
    assert [r["job_id"] for r in summary] == [j.job_id for j in jobs]
    for r, row in zip(summary, rows):
        m = Map.load(out / r["map_file"])
        ref = _direct(row["source"], row["target"], "full", OPTS)
        np.testing.assert_array_equal(m.target, ref.target)
        np.testing.assert_array_equal(m.confidence, ref.confidence)
        assert r["status"] == "ok" and float(r["matched_fraction"]) == pytest.approx(m.matched_fraction, abs=1e-6)
        assert float(r["mean_confidence"]) == pytest.approx(m.mean_confidence, abs=1e-6)
        assert m.meta["batch"]["key"] and float(r["match_s"]) > 0
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "maps").iterdir()}
    rep2 = run_batch(read_manifest(tmp_path / "m.jsonl"), out, workers=2, progress=False)
    assert (rep2["ok"], rep2["reused"], rep2["ran"]) == (4, 4, 0)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "maps").iterdir()} == stamps
    # an edited input invalidates exactly the jobs that read it
    from nrp_core.mesh import load_shape
    from nrp_core.mesh.io import save_mesh

    s = load_shape(paths[0])
    save_mesh(paths[0], s.vertices * 1.1, s.faces)
    rep3 = run_batch(read_manifest(tmp_path / "m.jsonl"), out, workers=1, progress=False)
    assert (rep3["ok"], rep3["reused"], rep3["ran"]) == (4, 2, 2)


def _bad_inputs(folder: Path, good: Path) -> list[dict]:
    """Ten jobs that must each become one error row."""
    from nrp_core.mesh import load_shape
    from nrp_core.mesh.io import save_mesh

    folder.mkdir(parents=True, exist_ok=True)
    s = load_shape(good)
    save_mesh(folder / "full.ply", s.vertices, s.faces)
    data = (folder / "full.ply").read_bytes()
    (folder / "truncated.ply").write_bytes(data[: len(data) // 2])
    save_mesh(folder / "nan.off", s.vertices, s.faces)
    lines = (folder / "nan.off").read_text().splitlines()
    lines[4] = "nan 0 0"
    (folder / "nan.off").write_text("\n".join(lines) + "\n")
    lines = (folder / "full.ply").with_suffix(".off")
    save_mesh(lines, s.vertices, s.faces)
    txt = lines.read_text().splitlines()
    txt[-1] = "3 0 1 99999"
    (folder / "badindex.off").write_text("\n".join(txt) + "\n")
    (folder / "cloud.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 100\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n"
        + "".join(f"{a} {b} {c}\n" for a, b, c in np.random.default_rng(0).random((100, 3)))
    )
    (folder / "empty.ply").write_bytes(b"")
    (folder / "garbage.obj").write_bytes(b"this is not a mesh\x00\x01")
    save_mesh(folder / "tiny.ply", np.eye(4, 3), np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]]))
    g = str(good)
    return [
        {"source": str(folder / "truncated.ply"), "target": g, "mode": "full", "options": OPTS},
        {"source": str(folder / "nan.off"), "target": g, "mode": "full", "options": OPTS},
        {"source": str(folder / "badindex.off"), "target": g, "mode": "full", "options": OPTS},
        {"source": str(folder / "cloud.ply"), "target": g, "mode": "full", "options": OPTS},
        {"source": str(folder / "empty.ply"), "target": g, "mode": "full", "options": OPTS},
        {"source": str(folder / "garbage.obj"), "target": g, "mode": "full", "options": OPTS},
        {"source": str(folder / "tiny.ply"), "target": g, "mode": "full", "options": OPTS},
        {"source": str(folder / "missing.ply"), "target": g, "mode": "full", "options": OPTS},
        {"source": g, "target": g, "mode": "full", "options": {**OPTS, "no_such_option": 1}},
        {"source": g, "target": g, "mode": "sideways"},
    ]


@pytest.mark.slow
def test_corrupt_inputs_become_error_rows(tmp_path):
    paths = _meshes(tmp_path / "in", 8)
    good = [
        {"source": str(a), "target": str(b), "mode": "full", "options": OPTS} for a in paths for b in paths if a != b
    ][:40]
    bad = _bad_inputs(tmp_path / "bad", paths[0])
    rows = good[:20] + bad + good[20:]
    assert len(rows) == 50
    jobs = read_manifest(_jsonl(tmp_path / "m.jsonl", rows))
    rep = run_batch(jobs, tmp_path / "out", workers=2, progress=False)
    assert (rep["ok"], rep["errors"], rep["not_run"]) == (40, 10, 0)
    summary = read_summary(tmp_path / "out" / "summary.csv")
    errors = [r for r in summary if r["status"] == "error"]
    assert [r["job_id"] for r in errors] == [j.job_id for j in jobs[20:30]]
    expect = [
        "corrupt",
        "NaN",
        "corrupt",
        "no faces",
        "empty",
        "no mesh",
        "50",
        "no such file",
        "no_such_option",
        "unknown mode",
    ]
    for r, word in zip(errors, expect):
        assert word.lower() in r["message"].lower(), r["message"]
        assert "Fix" in r["message"], r["message"]
    assert len(list((tmp_path / "out" / "maps").glob("*.npz"))) == 40


def _finished_maps(out: Path) -> list[Path]:
    """Map files a batch has finished: not the hidden ``.NAME.npz.XXXX.tmp.npz`` of a write in progress."""
    maps = out / "maps"
    return [p for p in maps.glob("*.npz") if not p.name.startswith(".")] if maps.is_dir() else []


@pytest.mark.slow
def test_sigkill_then_resume(tmp_path):
    paths = _meshes(tmp_path / "in", 5)
    opts = {"k_final": 40, "n_samples": 160, "k_init": 10}  # about a second per job: time to kill mid-run
    rows = [
        {"source": str(paths[i]), "target": str(paths[(i + 1) % 5]), "mode": "full", "options": opts} for i in range(5)
    ]
    manifest = _jsonl(tmp_path / "m.jsonl", rows)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "nrp_core.cli", "--quiet", "batch", str(manifest), "-o", str(out), "--workers", "1"]
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if _finished_maps(out):
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the batch finished before it could be killed; make the jobs slower"
    kids_file = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
    kids = [int(x) for x in kids_file.read_text().split()] if kids_file.exists() else []
    os.kill(proc.pid, signal.SIGKILL)  # the batch process only, as an OOM kill would
    proc.wait()
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in _finished_maps(out)}
    assert 1 <= len(before) < 5
    for name in before:
        Map.load(out / "maps" / name)  # every file present is complete
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = read_summary(out / "summary.csv")
    assert [r["status"] for r in summary] == ["ok"] * 5
    assert sum(int(r["reused"]) for r in summary) == len(before)
    after = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in _finished_maps(out)}
    assert len(after) == 5 and all(after[n] == v for n, v in before.items())  # nothing finished was redone
    leftovers = [p.name for p in out.rglob("*") if p.is_file() and ".tmp" in p.name]
    assert leftovers == []

    def still_alive() -> list[int]:
        out = []
        for pid in kids:
            try:
                os.kill(pid, 0)
                out.append(pid)
            except ProcessLookupError:
                pass
        return out

    # the killed batch's workers notice within their 1 s watch interval and exit (no orphans)
    stop = time.monotonic() + 10
    alive = still_alive()
    while alive and time.monotonic() < stop:
        time.sleep(0.1)
        alive = still_alive()
    if alive:
        os.killpg(proc.pid, signal.SIGKILL)
    assert alive == []
    for r, row in list(zip(summary, rows))[-2:]:  # two of those finished after the restart
        m = Map.load(out / r["map_file"])
        np.testing.assert_array_equal(m.target, _direct(row["source"], row["target"], "full", opts).target)


def crash_once_task(job: dict, cache_dir=None) -> dict:
    """Kills its own worker process: once for a job named 'victim*' (marker file), always for 'poison'."""
    marker = Path(job["source"]).parent / f".crashed-{job['job_id']}"
    if job["job_id"] == "poison" or (job["job_id"].startswith("victim") and not marker.exists()):
        marker.write_text("x")
        os._exit(13)
    return run_job(job, cache_dir)


@pytest.mark.slow
def test_dead_local_worker_is_retried(tmp_path):
    paths = _meshes(tmp_path / "in", 4)
    rows = [
        {"source": str(paths[i]), "target": str(paths[(i + 1) % 4]), "mode": "full", "options": OPTS, "id": name}
        for i, name in enumerate(["a", "victim", "b", "poison"])
    ]
    rows.append({"source": str(paths[0]), "target": str(paths[2]), "mode": "full", "options": OPTS, "id": "c"})
    jobs = read_manifest(_jsonl(tmp_path / "m.jsonl", rows))
    rep = run_batch(jobs, tmp_path / "out", workers=2, progress=False, task=crash_once_task, max_attempts=2)
    summary = {r["job_id"]: r for r in read_summary(tmp_path / "out" / "summary.csv")}
    assert (rep["ok"], rep["errors"]) == (4, 1)
    assert summary["victim"]["status"] == "ok" and int(summary["victim"]["attempts"]) == 2
    assert summary["poison"]["status"] == "error" and "died 2 time(s)" in summary["poison"]["message"]
    for r in summary.values():
        if r["status"] == "ok":
            m = Map.load(tmp_path / "out" / r["map_file"])
            np.testing.assert_array_equal(m.target, _direct(r["source"], r["target"], "full", OPTS).target)


@pytest.mark.slow
def test_rerun_suspect_is_never_in_flight_beside_a_new_job(tmp_path):
    """Regression: the last suspect of a crash used to be submitted together with the next queued
    job; when that job was the poison, an innocent job died a second time and was reported failed."""
    paths = _meshes(tmp_path / "in", 3)
    rows = [
        {"source": str(paths[i]), "target": str(paths[(i + 1) % 3]), "mode": "full", "options": OPTS, "id": name}
        for i, name in enumerate(["victim", "innocent", "poison"])
    ]
    jobs = read_manifest(_jsonl(tmp_path / "m.jsonl", rows))
    rep = run_batch(jobs, tmp_path / "out", workers=2, progress=False, task=crash_once_task, max_attempts=2)
    summary = {r["job_id"]: r for r in read_summary(tmp_path / "out" / "summary.csv")}
    assert (rep["ok"], rep["errors"]) == (2, 1)
    assert summary["innocent"]["status"] == "ok" and int(summary["innocent"]["attempts"]) <= 2
    assert summary["poison"]["status"] == "error"


def _batch_after_first_map(tmp_path, n_jobs: int) -> tuple[subprocess.Popen, Path]:
    """``nrp batch`` of ``n_jobs`` small full matches in its own process group (stderr piped),
    returned once its first map is written (or after 120 s), with its output folder."""
    paths = _meshes(tmp_path / "in", n_jobs)
    opts = {"k_final": 40, "n_samples": 160, "k_init": 10}
    rows = [
        {"source": str(paths[i]), "target": str(paths[(i + 1) % n_jobs]), "mode": "full", "options": opts}
        for i in range(n_jobs)
    ]
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "nrp_core.cli",
        "--quiet",
        "batch",
        str(_jsonl(tmp_path / "m.jsonl", rows)),
        "-o",
        str(out),
        "--workers",
        "1",
    ]
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not _finished_maps(out):
        time.sleep(0.01)
    return proc, out


@pytest.mark.slow
def test_ctrl_c_says_finished_jobs_are_kept(tmp_path):
    proc, out = _batch_after_first_map(tmp_path, 4)
    assert proc.poll() is None, "the batch finished before it could be interrupted; make the jobs slower"
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert "finished are kept" in err and "run the same command again" in err, err
    assert "Traceback" not in err, err


@pytest.mark.slow
def test_learned_jobs_equal_nrp_predict(tmp_path):
    """A manifest of scans against a trained model file: each result is what 'nrp predict' writes."""
    from test_learn import SPEC, random_model

    from nrp_core.learn.architectures import diffusion_net
    from nrp_core.learn.predict import predict_map
    from nrp_core.mesh import load_shape

    paths = _meshes(tmp_path / "in", 3)
    model = random_model(diffusion_net(SPEC.n_inputs, 40, width=8, n_blocks=1, head=8), 40, np.random.default_rng(0))
    model.save(tmp_path / "model.npz")
    (tmp_path / "broken.npz").write_bytes(b"PK\x03\x04 truncated")
    lines = (
        ["scan,model"] + [f"{p},{tmp_path / 'model.npz'}" for p in paths] + [f"{paths[0]},{tmp_path / 'broken.npz'}"]
    )
    (tmp_path / "m.csv").write_text("\n".join(lines) + "\n")
    jobs = read_manifest(tmp_path / "m.csv")
    rep = run_batch(jobs, tmp_path / "out", workers=1, progress=False)
    assert (rep["ok"], rep["errors"]) == (3, 1)
    summary = read_summary(tmp_path / "out" / "summary.csv")
    assert "Fix" in summary[3]["message"]
    for r, p in zip(summary[:3], paths):
        got = Map.load(tmp_path / "out" / r["map_file"])
        want = predict_map(model, load_shape(p), source_name=str(p))
        np.testing.assert_array_equal(got.target, want.target)
        np.testing.assert_array_equal(got.topk_index, want.topk_index)
        np.testing.assert_allclose(got.topk_prob, want.topk_prob, rtol=1e-6)


@pytest.mark.slow
def test_worker_threads_cap_numba_too():
    """N workers x all-core SHOT kernels would oversubscribe the cores: the initialiser caps numba."""
    pytest.importorskip("numba")
    code = (
        "from nrp_core.batch.worker import set_worker_threads; set_worker_threads(1, None); "
        "import numba; print(numba.get_num_threads())"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.pop("NUMBA_NUM_THREADS", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_dask_cluster_on_localhost(tmp_path):
    pytest.importorskip("distributed")
    from distributed import Client

    paths = _meshes(tmp_path / "in", 4)
    rows = [
        {"source": str(paths[i]), "target": str(paths[(i + 1) % 4]), "mode": "full", "options": OPTS} for i in range(4)
    ]
    rows.append({"source": str(tmp_path / "in" / "missing.ply"), "target": str(paths[0]), "mode": "full"})
    jobs = read_manifest(_jsonl(tmp_path / "m.jsonl", rows))
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    # the workers import nrp_core from this checkout, and this module for crash_once_task
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests"), os.environ.get("PYTHONPATH", "")]),
    }
    logs = open(tmp_path / "dask.log", "w")
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            env=env,
            stdout=logs,
            stderr=logs,
            start_new_session=True,
        )
    ]
    try:
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "dask",
                        "worker",
                        addr,
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--local-directory",
                        str(tmp_path / "dask-work"),
                    ],
                    env=env,
                    stdout=logs,
                    stderr=logs,
                    start_new_session=True,
                )
            )
        with Client(addr, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        cache = tmp_path / "shared-cache"
        rep = run_batch(jobs, tmp_path / "out", scheduler=addr, cache_dir=cache, progress=False)
        assert (rep["ok"], rep["errors"]) == (4, 1) and "Dask cluster" in rep["executor"]
        summary = read_summary(tmp_path / "out" / "summary.csv")
        for r, row in zip(summary[:4], rows):
            m = Map.load(tmp_path / "out" / r["map_file"])
            ref = _direct(row["source"], row["target"], "full", OPTS)
            np.testing.assert_array_equal(m.target, ref.target)
            np.testing.assert_array_equal(m.confidence, ref.confidence)
        assert "no such file" in summary[4]["message"]
        assert len(list((cache / "eigenbasis").glob("*.npz"))) == 4  # per-shape work shared through the cache dir
        rep2 = run_batch(read_manifest(tmp_path / "m.jsonl"), tmp_path / "out", scheduler=addr, progress=False)
        # the missing source is an error row at planning (check_job_inputs), not a job sent to the cluster
        assert (rep2["reused"], rep2["ran"], rep2["errors"]) == (4, 0, 1)
        # a worker that dies mid-job: the scheduler reruns the job on another worker
        vic = read_manifest(_jsonl(tmp_path / "v.jsonl", [{**rows[0], "id": "victim"}, {**rows[1], "id": "other"}]))
        rep3 = run_batch(vic, tmp_path / "out_v", scheduler=addr, progress=False, task=crash_once_task)
        assert (rep3["ok"], rep3["errors"]) == (2, 0) and (tmp_path / "in" / ".crashed-victim").exists()
        m = Map.load(tmp_path / "out_v" / "maps" / "victim.npz")
        np.testing.assert_array_equal(m.target, _direct(rows[0]["source"], rows[0]["target"], "full", OPTS).target)
    finally:
        for p in reversed(procs):
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
        logs.close()


def test_cli_usage_errors(tmp_path):
    from nrp_core.cli import main

    assert main(["--quiet", "batch", "-o", str(tmp_path / "o")]) == 2
    assert main(["--quiet", "batch", str(tmp_path / "none.csv"), "-o", str(tmp_path / "o")]) == 2
    assert (
        main(
            ["--quiet", "batch", "--reference", "r.ply", "--folder", str(tmp_path / "nope"), "-o", str(tmp_path / "o")]
        )
        == 2
    )


@pytest.mark.slow
def test_cli_folder_against_reference(tmp_path, capsys):
    from nrp_core.cli import main

    paths = _meshes(tmp_path / "scans", 3)
    (tmp_path / "scans" / "notes.txt").write_text("not a scan")
    ref = paths[0]
    argv = [
        "--json",
        "--quiet",
        "batch",
        "--reference",
        str(ref),
        "--folder",
        str(tmp_path / "scans"),
        "-o",
        str(tmp_path / "out"),
        "--mode",
        "full",
        "--workers",
        "1",
    ]
    argv += [f"--option={k}={v}" for k, v in OPTS.items()]
    assert main(argv) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rep["command"] == "batch" and rep["ok"] and rep["jobs"] == 2 and rep["errors"] == 0
    summary = read_summary(tmp_path / "out" / "summary.csv")
    assert [r["job_id"] for r in summary] == ["s01__s00", "s02__s00"]
    for r in summary:
        m = Map.load(tmp_path / "out" / r["map_file"])
        assert m.n_source == 162 and m.meta["batch"]["options"] == OPTS
        np.testing.assert_array_equal(m.target, _direct(r["source"], str(ref), "full", OPTS).target)


@pytest.mark.slow
def test_batch_result_equals_nrp_match_command(tmp_path):
    """The same pair through 'nrp match' and through 'nrp batch': the same map and confidence arrays."""
    from nrp_core.cli import main

    paths = _meshes(tmp_path / "in", 2)
    assert (
        main(
            [
                "--quiet",
                "match",
                str(paths[0]),
                str(paths[1]),
                "-o",
                str(tmp_path / "single.npz"),
                "--mode",
                "full",
                "--k",
                "20",
            ]
        )
        == 0
    )
    (tmp_path / "m.csv").write_text(f'source,target,mode,options\n{paths[0]},{paths[1]},full,"{{""k_final"": 20}}"\n')
    assert (
        main(
            [
                "--quiet",
                "batch",
                str(tmp_path / "m.csv"),
                "-o",
                str(tmp_path / "out"),
                "--workers",
                "1",
                "--cache-dir",
                str(tmp_path / "own-cache"),
            ]
        )
        == 0
    )  # per-shape work computed again, not shared
    assert len(list((tmp_path / "own-cache" / "eigenbasis").glob("*.npz"))) == 2
    single, batch = Map.load(tmp_path / "single.npz"), Map.load(tmp_path / "out" / "maps" / "s00__s01.npz")
    np.testing.assert_array_equal(batch.target, single.target)
    np.testing.assert_array_equal(batch.confidence, single.confidence)
    assert batch.source_name == single.source_name and batch.target_name == single.target_name


# ---------------------------------------------------------------------- hostile manifests (#23)
@pytest.mark.slow
def test_nul_bytes_deep_json_fifos_and_devices_become_error_rows(tmp_path):
    """Bad rows are error rows at once: nothing hangs on a FIFO or /dev/zero (they are never opened)."""
    if not hasattr(os, "mkfifo"):
        pytest.skip("needs POSIX FIFOs")
    paths = _meshes(tmp_path / "in", 2)
    fifo = tmp_path / "pipe.ply"
    os.mkfifo(fifo)
    (tmp_path / "folder.ply").mkdir()
    good = {"source": str(paths[0]), "target": str(paths[1]), "mode": "full", "options": OPTS}
    lines = [
        json.dumps(good),
        json.dumps({"source": str(fifo), "target": str(paths[1])}),
        json.dumps({"source": "/dev/zero", "target": str(paths[1])}),
        json.dumps({"source": str(paths[0]), "target": str(tmp_path / "folder.ply")}),
        '{"source": "a\x00.ply", "target": "b.ply"}',
        "[" * 100000 + "]" * 100000,
        '{"source": "a.ply", "target": "b.ply", "options": ' + "[" * 5000 + "]" * 5000 + "}",
        json.dumps({"source": str(paths[0]), "target": "\u0000.ply"}),
    ]
    manifest = tmp_path / "m.jsonl"
    manifest.write_text("\n".join(lines) + "\n")
    t0 = time.monotonic()
    jobs = read_manifest(manifest)
    rep = run_batch(jobs, tmp_path / "out", workers=1, progress=False)
    assert time.monotonic() - t0 < 60
    assert (rep["ok"], rep["errors"], rep["not_run"]) == (1, 7, 0)
    rows = read_summary(tmp_path / "out" / "summary.csv")
    expect = [
        None,
        "FIFO",
        "character device",
        "is a folder",
        "NUL byte",
        "nested more than 64 levels",
        "nested more than 64 levels",
        "NUL byte",
    ]
    for row, words in zip(rows, expect):
        if words is None:
            assert row["status"] == "ok"
        else:
            assert row["status"] == "error" and words in row["message"] and "Fix:" in row["message"], row
    # the same for a CSV manifest with a NUL byte in one row (csv.Error before)
    deep = "[" * 5000 + "]" * 5000
    (tmp_path / "m.csv").write_text(
        f"source,target,options\n{paths[0]},{paths[1]}\n{paths[0]}\x00,{paths[1]}\n{paths[0]},{paths[1]},{deep}\n"
    )
    jobs = read_manifest(tmp_path / "m.csv")
    assert [bool(j.problem) for j in jobs] == [False, True, True]
    assert "line 3" in jobs[1].problem and "NUL byte" in jobs[1].problem
    assert "line 4" in jobs[2].problem and "options: JSON nested more than 64" in jobs[2].problem


def _batch_cli(tmp_path, *extra: str) -> subprocess.CompletedProcess:
    paths = _meshes(tmp_path / "in", 2)
    manifest = _jsonl(tmp_path / "m.jsonl", [{"source": str(paths[0]), "target": str(paths[1]), "options": OPTS}])
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "nrp_core.cli", "--quiet", "batch", str(manifest), "-o", str(tmp_path / "out"), *extra]
    return subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "extra,words",
    [
        (["--workers", "-2"], "--workers: must be a whole number >= 1"),
        (["--workers", "0"], "--workers: must be a whole number >= 1"),
        (["--max-attempts", "x"], "'x' is not a whole number"),
        (["--scheduler", "tcp://127.0.0.1:1"], "cannot reach the Dask scheduler"),
    ],
)
@pytest.mark.slow
def test_bad_workers_or_unreachable_scheduler_leave_nothing_behind(tmp_path, extra, words):
    if "--scheduler" in extra:
        # the library path (the CLI waits the full 30 s connect timeout): nothing may be created either
        import functools

        from nrp_core.batch import runner

        orig = runner.DaskExecutor
        runner.DaskExecutor = functools.partial(orig, timeout=1.0)
        try:
            paths = _meshes(tmp_path / "in", 2)
            with pytest.raises(NRPInputError, match=words):
                run_batch(
                    read_manifest(_jsonl(tmp_path / "m.jsonl", [{"source": str(paths[0]), "target": str(paths[1])}])),
                    tmp_path / "out",
                    scheduler=extra[1],
                    progress=False,
                )
        finally:
            runner.DaskExecutor = orig
    else:
        done = _batch_cli(tmp_path, *extra)
        lines = [ln for ln in done.stderr.splitlines() if ln.startswith("error:")]
        assert done.returncode == 2 and len(lines) == 1 and words in lines[0], done.stderr
    assert not (tmp_path / "out").exists()  # no .lock, no summary.csv, no folder
    with pytest.raises(NRPInputError, match="--workers must be at least 1"):
        run_batch(read_manifest(tmp_path / "m.jsonl"), tmp_path / "out", workers=-2, progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_sigterm_writes_the_summary_of_what_finished(tmp_path):
    proc, out = _batch_after_first_map(tmp_path, 5)
    assert proc.poll() is None, "the batch finished before it could be stopped; make the jobs slower"
    kids_file = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
    kids = [int(x) for x in kids_file.read_text().split()] if kids_file.exists() else []
    os.kill(proc.pid, signal.SIGTERM)  # the batch process only, as 'kill PID' or a cluster's job limit does
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 1
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "finished are kept" in lines[0] and "Traceback" not in err, err
    summary = read_summary(out / "summary.csv")
    finished = {p.name for p in _finished_maps(out)}
    assert len(summary) == 5 and 1 <= len(finished) < 5
    assert {r["map_file"].split("/")[-1] for r in summary if r["status"] == "ok"} == finished
    assert all(r["status"] == "not_run" for r in summary if r["status"] != "ok")
    assert [p.name for p in out.rglob("*") if ".tmp" in p.name] == []

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True

    stop = time.monotonic() + 10  # the worker and the resource tracker end with the batch
    while any(alive(p) for p in kids) and time.monotonic() < stop:
        time.sleep(0.1)
    assert not any(alive(p) for p in kids)


def test_a_stop_between_saving_a_map_and_recording_it_still_lists_the_map(tmp_path, monkeypatch):
    """Regression (CI): SIGTERM landed after a map file was saved but before the runner recorded
    it, and the summary called that job 'not_run' while its map was on disk."""
    from nrp_core.batch.store import OutputDir

    paths = _meshes(tmp_path / "in", 3)
    rows = [{"source": str(paths[i]), "target": str(paths[i + 1]), "mode": "full", "options": OPTS} for i in range(2)]
    jobs = read_manifest(_jsonl(tmp_path / "m.jsonl", rows))
    save = OutputDir.write_result

    def save_then_stop(self, job, m, info):
        save(self, job, m, info)
        raise KeyboardInterrupt

    monkeypatch.setattr(OutputDir, "write_result", save_then_stop)
    with pytest.raises(KeyboardInterrupt):
        run_batch(jobs, tmp_path / "out", workers=1, progress=False)
    summary = read_summary(tmp_path / "out" / "summary.csv")
    finished = {p.name for p in _finished_maps(tmp_path / "out")}
    assert len(finished) == 1
    assert {r["map_file"].split("/")[-1] for r in summary if r["status"] == "ok"} == finished
    assert [r["status"] for r in summary].count("not_run") == 1
