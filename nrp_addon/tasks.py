"""What each operator does, split into the three steps a background run needs.

1. ``Task.__init__`` (main thread): check the selection and read the meshes into
   arrays; bad input raises :class:`NRPInputError` with the text the user sees.
2. ``Task.compute(progress)`` (any thread, no bpy): call nrp_core; returns arrays.
   ``progress(fraction, message)`` may raise ``NRPCancelled``.
3. ``Task.apply(context, result)`` (main thread): write the attributes of
   docs/contracts.md; on any failure every touched object is put back as it was.

Nothing is written before step 3, so a cancelled or failed run leaves the scene
exactly as it was.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from nrp_core.cache import cache_settings
from nrp_core.errors import NRPInputError
from nrp_core.modes import MATCH_MODES
from nrp_core.fmaps.full.quality import low_quality_warning, quality_of
from nrp_core.scene_calls import find_parts_in, match_onto, reference_side, solve_puzzle_of

from . import colors, mesh_io
from .mesh_io import type_phrase

ProgressFn = Callable[[float, str], None]

#: Largest mesh (vertices) each method accepts from the add-on, unless the core
#: module declares its own ``MAX_VERTICES``. Above this a run takes many minutes in
#: the UI; the message tells the user to decimate.
DEFAULT_VERTEX_LIMITS = {"match": 150_000, "parts": 100_000, "puzzle": 100_000}


def core_available(module: str, function: str) -> bool:
    """True when ``nrp_core.<module>`` imports and defines ``function``."""
    name = f"nrp_core.{module}"
    try:
        if importlib.util.find_spec(name) is None:
            return False
        return callable(getattr(importlib.import_module(name), function, None))
    except Exception:  # a half-written core module must not break the add-on
        return False


def vertex_limit(method: str) -> int:
    mod = {"match": "nrp_core.match", "parts": "nrp_core.parts", "puzzle": "nrp_core.puzzle"}[method]
    try:
        lim = getattr(importlib.import_module(mod), "MAX_VERTICES", None)
    except Exception:
        lim = None
    return int(lim) if isinstance(lim, int) and lim > 0 else DEFAULT_VERTEX_LIMITS[method]


# ------------------------------------------------------------------ selection
def selection_problem(context, *, need_active: bool, min_count: int, what: str) -> str | None:
    """Why the selection cannot run ``what`` (the poll message), or None when it can."""
    if context.mode != "OBJECT":
        return ("NRP works in Object Mode (mesh data cannot be read or written in Edit Mode). "
                "Fix: press Tab to return to Object Mode")
    selected = list(context.selected_objects or [])
    active = context.active_object
    if not selected:
        return f"Nothing selected. Fix: {what}"
    for ob in selected:
        if ob.type != "MESH":
            return f"'{ob.name}' is {type_phrase(ob.type)}, not a mesh. Fix: select mesh objects only; {what}"
    if need_active and (active is None or active not in selected):
        return f"No active mesh. Fix: {what}"
    if len(selected) < min_count:
        names = ", ".join(f"'{o.name}'" for o in selected)
        return f"Only {len(selected)} mesh selected ({names}); this needs at least {min_count}. Fix: {what}"
    return None


def _require_selection(context, **kw) -> tuple[Any, list]:
    problem = selection_problem(context, **kw)
    if problem:
        raise NRPInputError(problem)
    active = context.active_object
    others = sorted((o for o in context.selected_objects if o != active), key=lambda o: o.name)
    return active, others


def _read(context, objects, method: str) -> list[mesh_io.MeshArrays]:
    dg = context.evaluated_depsgraph_get()
    limit = vertex_limit(method)
    out = []
    for ob in objects:
        n = len(ob.data.vertices)
        if n > limit:
            raise NRPInputError(
                f"'{ob.name}' has {n:,} vertices; {method.title()} accepts up to {limit:,} in Blender "
                f"(above that a run takes many minutes). Fix: add a Decimate modifier (ratio about "
                f"{max(limit / n * 0.9, 0.01):.2f}) and apply it to a copy, or run 'nrp {method}' from the command line.")
        arrays = mesh_io.read_object(ob, dg)
        mesh_io.check_writable(ob)
        out.append(arrays)
    return out


@dataclass(frozen=True)
class CacheChoice:
    """The cache one run gives nrp_core: its folder (None: the core's default) and size limit in bytes."""

    directory: str | None = None
    max_bytes: int | None = None


def _cache_arguments(cache: "CacheChoice | str | None") -> tuple[str | None, int | None] | None:
    """``(absolute folder or None, max_bytes or None)`` for :func:`nrp_core.cache.cache_settings`,
    or None for the core's default cache."""
    if cache is None:
        return None
    if not isinstance(cache, CacheChoice):
        cache = CacheChoice(str(cache))
    directory = os.path.abspath(os.path.expanduser(cache.directory)) if cache.directory else None
    return directory, cache.max_bytes


@contextmanager
def _cache_env(cache: "CacheChoice | str | None"):
    """Give nrp_core the add-on's cache (folder, size limit) for the calls in this block.

    Through :func:`nrp_core.cache.cache_settings`, a context variable of the calling (worker)
    thread: no environment variable is changed, and other threads are not affected.
    """
    arguments = _cache_arguments(cache)
    if arguments is None:
        yield
        return
    with cache_settings(*arguments):
        yield


def _mesh_tuple(m: mesh_io.MeshArrays) -> tuple:
    return (m.name, m.vertices, m.triangles)


class _Task:
    """Shared machinery: the computation in a worker thread or process, and the apply step
    that writes per-object results atomically and puts everything back on failure.

    A task with a long computation defines :meth:`core_call`: a module-level nrp_core
    function and its keyword arguments (arrays, no bpy), run by :meth:`compute` here or, by
    :meth:`start_job`, in a child process.
    """

    label = "NRP"
    method = "nrp"
    cache_dir: "CacheChoice | str | None" = None

    def core_call(self) -> tuple[Callable, dict[str, Any]] | None:
        return None

    def compute(self, progress: ProgressFn) -> dict[str, Any]:
        """Run the computation in this thread (any thread but no bpy); may raise ``NRPCancelled``."""
        fn, kwargs = self.core_call()
        with _cache_env(self.cache_dir):
            return fn(**kwargs, progress=progress)

    def start_job(self, use_process: bool = True):
        """Start the computation for the interactive path: in a child process when the task has
        a :meth:`core_call` and ``use_process`` (Blender's interface then never waits on it),
        else, or when no process can be started, in a worker thread."""
        from . import jobs

        call = self.core_call() if use_process else None
        if call is not None:
            from nrp_core.process_job import ProcessJob

            try:
                return ProcessJob(call[0], call[1], cache=_cache_arguments(self.cache_dir)).start()
            except (OSError, RuntimeError, ValueError) as exc:
                print(f"NRP {self.label}: no worker process ({exc}); computing in a thread instead")
        return jobs.Job(self.compute).start()

    def _write_all(self, context, per_object: dict[str, dict[str, Any]]) -> None:
        objs = []
        for name, res in per_object.items():
            ob = context.scene.objects.get(name) or None
            if ob is None or ob.type != "MESH":
                raise NRPInputError(f"'{name}' was deleted or renamed while NRP was running; nothing was written. Fix: run it again.")
            if ob.mode == "EDIT":
                raise NRPInputError(f"'{name}' was switched to Edit Mode while NRP was running; nothing was written. "
                                    "Fix: press Tab to return to Object Mode and run it again.")
            if len(ob.data.vertices) != len(res["match"]):
                raise NRPInputError(f"'{name}' was edited while NRP was running ({len(ob.data.vertices)} vertices now, "
                                    f"{len(res['match'])} before); nothing was written. Fix: run it again.")
            objs.append((ob, res))
        snaps = [(ob, mesh_io.snapshot(ob)) for ob, _ in objs]
        try:
            for ob, res in objs:
                res = dict(res)
                mesh_io.write_results(ob, method=res.pop("method", self.method), **res)
        except BaseException:
            for ob, snap in snaps:
                mesh_io.restore(ob, snap)
            raise
        self.written = [ob.name for ob, _ in objs]  # what viewport.show_result shows


# ---------------------------------------------------------------------- match
class MatchTask(_Task):
    """The active mesh is the reference; every other selected mesh is matched onto it."""

    label = "Match"
    method = "match"
    HINT = "select the mesh(es) to match, then Shift-click the reference mesh so it is active"

    def __init__(self, context, mode: str = "auto", cache_dir: str | None = None) -> None:
        if mode not in MATCH_MODES:
            raise NRPInputError(f"unknown mode '{mode}'. Fix: use 'auto', 'full', 'partial' or 'partial2partial'.")
        active, others = _require_selection(context, need_active=True, min_count=2, what=self.HINT)
        arrays = _read(context, [active] + others, "match")
        self.reference, self.sources = arrays[0], arrays[1:]
        self.mode = mode
        self.cache_dir = cache_dir
        self.notes = [n for a in arrays for n in a.notes]

    def core_call(self) -> tuple[Callable, dict[str, Any]]:
        return match_onto, {"reference": _mesh_tuple(self.reference), "sources": [_mesh_tuple(m) for m in self.sources],
                            "mode": self.mode}

    def apply(self, context, result: dict[str, Any]) -> dict[str, Any]:
        ref = self.reference
        ref_color = result.get("reference_colors")  # computed with the match, off the main thread
        if ref_color is None:
            ref_color = colors.region_colors(ref.vertices, ref.triangles)
        per_object: dict[str, dict[str, Any]] = {}
        fractions, confs, qualities = [], [], []
        first = None
        for name, m in result["maps"].items():
            match = np.asarray(m.target, dtype=np.int64)
            conf = np.asarray(m.confidence, dtype=np.float32)
            used = (m.meta or {}).get("mode", self.mode)
            per_object[name] = dict(color=colors.pull_colors(ref_color, match), match=match, confidence=conf,
                                    part=np.where(match >= 0, 0, -1), partner=ref.name,
                                    method=f"match ({used})" if used == self.mode else f"match ({self.mode}: {used})")
            fractions.append(m.matched_fraction)
            confs.append(m.mean_confidence)
            q = quality_of(m.meta)
            if q is not None:
                qualities.append(q)
            low = low_quality_warning(m.meta, name)
            if low:
                self.notes.append(low)
            first = first or name
        side = result.get("reference_side") or reference_side(result["maps"][first], ref.n_vertices, ref.triangles)
        inv = side["inverse"]
        per_object[ref.name] = dict(color=colors.pull_colors(ref_color, np.where(inv >= 0, np.arange(ref.n_vertices), -1)),
                                    match=inv, confidence=side["confidence"], part=side["part"],
                                    partner=first)  # grey: no partner
        self._write_all(context, per_object)
        return {"seconds": result["seconds"], "matched_fraction": float(np.mean(fractions)),
                "mean_confidence": float(np.mean(confs)), "objects": len(per_object),
                "quality": min(qualities) if qualities else -1.0,
                "message": f"matched {len(self.sources)} mesh(es) to '{ref.name}'"}


# ---------------------------------------------------------------------- parts
class FindPartsTask(_Task):
    """The active mesh is the query part; the other selected meshes are searched for copies of it.

    Calls ``nrp_core.parts.find_parts(query, [targets...], k=K or None, progress=cb)``
    once, with all targets as one scene. Its result (:class:`nrp_core.parts.PartsResult`)
    holds, best part first: ``maps`` (K, n_query) target vertex per query vertex (-1
    none, in the original numbering of target ``target_index[k]``), ``target_index``
    (K,), ``confidence`` (K, n_query) in [0, 1], ``scores`` (K,), ``sizes`` (K,).
    """

    label = "Find Parts"
    method = "parts"
    HINT = "select the target mesh(es), then Shift-click the query part so it is active"

    def __init__(self, context, k: int = 0, cache_dir: str | None = None) -> None:
        active, others = _require_selection(context, need_active=True, min_count=2, what=self.HINT)
        arrays = _read(context, [active] + others, "parts")
        self.query, self.targets = arrays[0], arrays[1:]
        self.k = int(k)
        self.cache_dir = cache_dir
        self.notes = [n for a in arrays for n in a.notes]

    def core_call(self) -> tuple[Callable, dict[str, Any]]:
        return find_parts_in, {"query": _mesh_tuple(self.query), "targets": [_mesh_tuple(t) for t in self.targets],
                               "k": self.k}

    def apply(self, context, result: dict[str, Any]) -> dict[str, Any]:
        qc = result.get("query_colors")  # computed with the search, off the main thread
        if qc is None:
            qc = colors.region_colors(self.query.vertices, self.query.triangles)
        maps, tidx, pconf = result["maps"], result["target_index"], result["confidence"]
        per_object: dict[str, dict[str, Any]] = {}
        for ti, tgt in enumerate(self.targets):
            n = tgt.n_vertices
            match = np.full(n, -1, np.int64)
            part = np.full(n, -1, np.int64)
            conf = np.zeros(n, np.float32)
            col = np.tile(colors.UNMATCHED, (n, 1))
            # Worse parts first, so the better part wins where two claim a vertex.
            for k in np.flatnonzero(tidx == ti)[::-1]:
                ok = np.flatnonzero(maps[k] >= 0)
                tv = maps[k][ok]
                match[tv], part[tv], conf[tv], col[tv] = ok, k, pconf[k][ok], qc[ok]
            per_object[tgt.name] = dict(color=col, match=match, confidence=conf, part=part, partner=self.query.name)
        if maps.shape[0]:
            qm, qconf = maps[0], pconf[0]
            partner = self.targets[int(tidx[0])].name
        else:
            qm, qconf, partner = np.full(self.query.n_vertices, -1, np.int64), np.zeros(self.query.n_vertices, np.float32), ""
        per_object[self.query.name] = dict(color=np.where((qm >= 0)[:, None], qc, colors.UNMATCHED), match=qm,
                                           confidence=np.where(qm >= 0, qconf, 0), part=np.where(qm >= 0, 0, -1),
                                           partner=partner)
        self._write_all(context, per_object)
        ok = qm >= 0
        return {"seconds": result["seconds"], "matched_fraction": float(ok.mean()),
                "mean_confidence": float(qconf[ok].mean()) if ok.any() else 0.0, "objects": len(per_object),
                "message": f"found {maps.shape[0]} part(s) like '{self.query.name}'"}


# --------------------------------------------------------------------- puzzle
class SolvePuzzleTask(_Task):
    """All selected meshes are pieces of one puzzle.

    Calls ``nrp_core.puzzle.solve_puzzle(pieces, progress=cb)``, which returns
    ``labels``: one int64 (n_i,) global label array per piece (-1 none) and
    ``pairs``: {(i, j): Map piece i -> piece j} (the ``nrp puzzle`` contract), as an
    object or a dict. NOTE for the puzzle engineer: adapt ``_call`` only if it differs.
    """

    label = "Solve Puzzle"
    method = "puzzle"
    HINT = "select all the pieces (at least two meshes)"

    def __init__(self, context, cache_dir: str | None = None) -> None:
        _require_selection(context, need_active=False, min_count=2, what=self.HINT)
        objs = sorted(context.selected_objects, key=lambda o: o.name)
        self.pieces = _read(context, objs, "puzzle")
        self.cache_dir = cache_dir
        self.notes = [n for a in self.pieces for n in a.notes]

    def core_call(self) -> tuple[Callable, dict[str, Any]]:
        return solve_puzzle_of, {"pieces": [_mesh_tuple(p) for p in self.pieces]}

    def apply(self, context, result: dict[str, Any]) -> dict[str, Any]:
        per_object: dict[str, dict[str, Any]] = {}
        matched = []
        for i, p in enumerate(self.pieces):
            labels = result["labels"][i]
            match = np.full(p.n_vertices, -1, np.int64)
            conf = np.zeros(p.n_vertices, np.float32)
            partner = ""
            best = -1.0
            for (a, b), m in result["pairs"].items():
                if a == i and m.matched_fraction > best:
                    best, partner = m.matched_fraction, self.pieces[b].name
                    match, conf = np.asarray(m.target, np.int64), np.asarray(m.confidence, np.float32)
            per_object[p.name] = dict(color=colors.label_colors(labels), match=match, confidence=conf,
                                      part=labels, partner=partner)
            matched.append(float((labels >= 0).mean()))
        self._write_all(context, per_object)
        return {"seconds": result["seconds"], "matched_fraction": float(np.mean(matched)),
                "mean_confidence": float(np.mean([np.mean(r["confidence"]) for r in per_object.values()])),
                "objects": len(per_object), "message": f"solved a puzzle of {len(self.pieces)} pieces"}
