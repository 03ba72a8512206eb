"""Eigenbasis speed: nrp's solver vs the plain ``scipy.sparse.linalg.eigsh`` baseline.

Meshes: bumpy tori with jittered vertices (generated here), 5k / 25k / 100k vertices,
``k = 100``. Both solvers get the same ``(S, M)`` from :func:`nrp_core.spectral.laplacian`
(the Laplacian itself is not timed). Baseline: ``eigsh(S, k, M=M, sigma=-0.01)``.
Ours: :func:`nrp_core.spectral.eigen.solve_eigenpairs` (factorisation included).
Runs alternate baseline / ours within each repeat so machine noise hits both;
medians, the ratio and the largest relative eigenvalue difference are reported, with
the load average before and after each size.
Also measured once per size ("ideas"): the factorisation and 8/16/100-right-hand-side
solve times of both backends (CHOLMOD via ``cholespy`` when installed, SuperLU), the
block solver's time per phase with each backend, and the baseline with one BLAS
thread (to separate the threading effect from the algorithm).

    .venv/bin/python benchmarks/bench_eigen.py [--repeats 3] [--repeats-100k 3] [--sizes 5k,25k,100k] [--no-ideas]

Writes ``benchmarks/results/eigen.json``. Takes about 3 minutes on a quiet 2-core
machine (100k: ~25 s per repeat, ~40 s of ideas).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy
import scipy.sparse.linalg as sla

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nrp_core.mesh import make_shape  # noqa: E402
from nrp_core.spectral import (  # noqa: E402
    laplacian,
    solvers,  # noqa: E402
    stiffness_and_mass,
)
from nrp_core.spectral.eigen import _blas_threads, solve_eigenpairs  # noqa: E402

SIZES = {"5k": (100, 50), "25k": (250, 100), "100k": (500, 200)}
K = 100


def bumpy_torus(nu: int, nv: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Torus R=1, r=0.4 with bumps and parameter jitter: ``nu * nv`` vertices."""
    rng = np.random.default_rng(seed)
    u = np.arange(nu) / nu * 2 * np.pi
    v = np.arange(nv) / nv * 2 * np.pi
    U, W = np.meshgrid(u, v, indexing="ij")
    U = U + rng.uniform(-0.3, 0.3, U.shape) * (2 * np.pi / nu)
    W = W + rng.uniform(-0.3, 0.3, W.shape) * (2 * np.pi / nv)
    r = 0.4 * (1 + 0.06 * np.sin(5 * U) * np.cos(3 * W) + 0.03 * np.sin(11 * U + 2 * W))
    V = np.stack(
        [((1 + r * np.cos(W)) * np.cos(U)).ravel(), ((1 + r * np.cos(W)) * np.sin(U)).ravel(), (r * np.sin(W)).ravel()],
        1,
    )
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F.astype(np.int64)


def rel_diff(ev: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """(max relative difference over the non-zero eigenvalues, |difference| of the zero one)."""
    ev, ref = np.sort(ev), np.sort(ref)
    nz = ref > 1e-8 * ref.max()
    return float(np.max(np.abs(ev[nz] - ref[nz]) / ref[nz])), float(np.max(np.abs(ev[~nz] - ref[~nz]), initial=0.0))


def backend_micro(S, mass: np.ndarray, sigma: float, backend: str) -> dict:
    """Factorisation and multi-RHS solve seconds of one backend (one run each)."""
    t, (solve, used) = timed(lambda: solvers.factorise(S, mass, sigma, backend))
    out = {"backend": used, "factorise_s": t}
    rng = np.random.default_rng(0)
    for r in (8, 16, 100):
        b = rng.standard_normal((S.shape[0], r))
        out[f"solve_{r}_rhs_s"] = timed(lambda b=b: solve(b))[0]
    return out


def block_profile(S, mass: np.ndarray, sigma: float, backend: str) -> dict:
    """One block shift-invert run: total seconds, seconds per phase, solves."""
    prof: dict = {}
    t, (_, _, info) = timed(lambda: solvers.block_shift_invert(S, mass, K, sigma, backend=backend, profile=prof))
    return {"total_s": t, "phases_s": prof, "solves": info.solves, "cycles": info.cycles, "backend": info.factorisation}


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def timed_cpu(fn):
    """(wall seconds, process CPU seconds, result): CPU time is less distorted by a busy machine."""
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t, time.process_time() - c, out


def _version_or_none(dist: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--repeats-100k", type=int, default=3)
    ap.add_argument("--sizes", default="5k,25k,100k")
    ap.add_argument("--no-ideas", action="store_true")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "eigen.json"))
    args = ap.parse_args()

    from importlib.metadata import version

    import igl  # noqa: F401  (version below)

    try:
        import threadpoolctl

        tp = threadpoolctl.threadpool_info()
    except ImportError:
        threadpoolctl, tp = None, []
    result = {
        "benchmark": "eigenbasis k=100: nrp block shift-invert (CHOLMOD when installed) vs plain scipy eigsh(S, k, M=M, sigma=-0.01)",
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "loadavg_start": list(os.getloadavg()),
            "blas": [{k: d.get(k) for k in ("internal_api", "version", "num_threads")} for d in tp],
        },
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "libigl": version("libigl"),
            "cholespy": _version_or_none("cholespy"),
        },
        "k": K,
        "sizes": {},
    }
    for name in args.sizes.split(","):
        nu, nv = SIZES[name]
        V, F = bumpy_torus(nu, nv)
        shape = make_shape(V, F, name=f"torus{name}")
        S, M = laplacian(shape)
        _, mass, method = stiffness_and_mass(shape)
        reps = args.repeats_100k if name == "100k" else args.repeats
        load_before = list(os.getloadavg())
        base_t, ours_t, ours_info, base_cpu, ours_cpu = [], [], [], [], []
        ref = ours = None
        for r in range(reps):
            order = ("base", "ours") if r % 2 == 0 else ("ours", "base")
            for which in order:
                if which == "base":
                    t, c, (ev, _) = timed_cpu(lambda S=S, M=M: sla.eigsh(S, K, M=M, sigma=-0.01))
                    base_t.append(t)
                    base_cpu.append(c)
                    ref = ev
                else:
                    t, c, (ev, X, solver) = timed_cpu(lambda S=S, mass=mass: solve_eigenpairs(S, mass, K))
                    ours_t.append(t)
                    ours_cpu.append(c)
                    ours = (ev, X)
                    ours_info.append(solver)
                print(f"{name} rep {r} {which}: {t:.2f} s", file=sys.stderr, flush=True)
        rd, zd = rel_diff(ours[0], ref)
        X = ours[1]
        orth = float(np.abs(X.T @ (mass[:, None] * X) - np.eye(K)).max())
        entry = {
            "n_vertices": shape.n_vertices,
            "laplacian": method,
            "repeats": reps,
            "baseline_s": base_t,
            "ours_s": ours_t,
            "baseline_median_s": float(np.median(base_t)),
            "ours_median_s": float(np.median(ours_t)),
            "ratio_baseline_over_ours": float(np.median(base_t) / np.median(ours_t)),
            "baseline_cpu_s": base_cpu,  # process CPU seconds (all threads; the baseline uses the default BLAS threads)
            "ours_cpu_s": ours_cpu,
            "max_rel_eigenvalue_diff": rd,
            "zero_eigenvalue_abs_diff": zd,
            "m_orthonormality_error": orth,
            "solver": ours_info[-1],
            "factorisation_auto": "cholmod" if solvers.cholmod_available() else "superlu",
            "loadavg_before": load_before,
            "loadavg_after": list(os.getloadavg()),
        }
        if not args.no_ideas:
            ideas = {}
            sigma = solvers.default_sigma(mass)
            backends = ["superlu"] + (["cholmod"] if solvers.cholmod_available() else [])
            with _blas_threads(1):  # as solve_eigenpairs runs
                for backend in backends:
                    ideas[f"{backend}_factor_and_solves"] = backend_micro(S, mass, sigma, backend)
                    ideas[f"block_solver_{backend}"] = block_profile(S, mass, sigma, backend)
            if threadpoolctl is not None:
                with threadpoolctl.threadpool_limits(1):
                    t, c, _ = timed_cpu(lambda S=S, M=M: sla.eigsh(S, K, M=M, sigma=-0.01))
                ideas["baseline_one_blas_thread_s"] = t
                ideas["baseline_one_blas_thread_cpu_s"] = c
            entry["ideas_single_run"] = ideas
            print(f"{name} ideas: {json.dumps(ideas)}", file=sys.stderr, flush=True)
        result["sizes"][name] = entry
        print(
            json.dumps(
                {
                    name: {
                        k: entry[k]
                        for k in (
                            "baseline_median_s",
                            "ours_median_s",
                            "ratio_baseline_over_ours",
                            "max_rel_eigenvalue_diff",
                        )
                    }
                }
            ),
            flush=True,
        )
    result["machine"]["loadavg_end"] = list(os.getloadavg())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(out)
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
