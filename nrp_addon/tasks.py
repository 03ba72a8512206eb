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
import inspect
import os
import time
from contextlib import contextmanager
from typing import Any, Callable

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.maps import inverse_vertex_map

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


@contextmanager
def _cache_env(cache_dir: str | None):
    """Give nrp_core the add-on's cache directory for one run via ``NRP_CACHE_DIR``."""
    if not cache_dir:
        yield
        return
    old = os.environ.get("NRP_CACHE_DIR")
    os.environ["NRP_CACHE_DIR"] = os.path.abspath(os.path.expanduser(cache_dir))
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("NRP_CACHE_DIR", None)
        else:
            os.environ["NRP_CACHE_DIR"] = old


def _call_core(fn: Callable, *args, cache_dir: str | None, **kwargs):
    """Call a core function, passing ``cache_dir`` explicitly when it takes one."""
    params = inspect.signature(fn).parameters
    if cache_dir and "cache_dir" in params:
        return fn(*args, cache_dir=cache_dir, **kwargs)
    with _cache_env(cache_dir):
        return fn(*args, **kwargs)


def _sub_progress(progress: ProgressFn, i: int, n: int, label: str) -> ProgressFn:
    def cb(fraction: float, message: str) -> None:
        progress((i + min(max(float(fraction), 0.0), 1.0)) / n, f"{label}: {message}")
    return cb


class _Task:
    """Shared apply machinery: write per-object results atomically, put back on failure."""

    label = "NRP"
    method = "nrp"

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
        if mode not in ("auto", "full", "partial", "partial2partial"):
            raise NRPInputError(f"unknown mode '{mode}'. Fix: use 'auto', 'full', 'partial' or 'partial2partial'.")
        active, others = _require_selection(context, need_active=True, min_count=2, what=self.HINT)
        arrays = _read(context, [active] + others, "match")
        self.reference, self.sources = arrays[0], arrays[1:]
        self.mode = mode
        self.cache_dir = cache_dir
        self.notes = [n for a in arrays for n in a.notes]

    def compute(self, progress: ProgressFn) -> dict[str, Any]:
        from nrp_core.match import match_shapes
        from nrp_core.mesh import make_shape

        t0 = time.perf_counter()
        ref = make_shape(self.reference.vertices, self.reference.triangles, name=self.reference.name)
        maps = {}
        for i, src in enumerate(self.sources):
            cb = _sub_progress(progress, i, len(self.sources), f"{src.name} -> {ref.name}")
            shape = make_shape(src.vertices, src.triangles, name=src.name)
            maps[src.name] = _call_core(match_shapes, shape, ref, mode=self.mode, progress=cb, cache_dir=self.cache_dir)
        progress(1.0, "done")
        return {"maps": maps, "seconds": time.perf_counter() - t0}

    def apply(self, context, result: dict[str, Any]) -> dict[str, Any]:
        ref = self.reference
        ref_color = colors.region_colors(ref.vertices, ref.triangles)
        per_object: dict[str, dict[str, Any]] = {}
        fractions, confs = [], []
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
            first = first or (name, match, conf)
        inv, inv_conf = inverse_vertex_map(first[1], first[2], ref.n_vertices)
        inv_conf = inv_conf.astype(np.float32)
        ref_part = np.where(inv >= 0, 0, -1)
        region = (getattr(result["maps"][first[0]], "extras", None) or {}).get("target_region")
        if region is not None and np.shape(region) == (ref.n_vertices,):
            ref_part = np.where(np.asarray(region) > 0, 0, -1)  # partial match: the region the piece covers
        per_object[ref.name] = dict(color=colors.pull_colors(ref_color, np.where(inv >= 0, np.arange(ref.n_vertices), -1)),
                                    match=inv, confidence=inv_conf, part=ref_part, partner=first[0])  # grey: no partner
        self._write_all(context, per_object)
        return {"seconds": result["seconds"], "matched_fraction": float(np.mean(fractions)),
                "mean_confidence": float(np.mean(confs)), "objects": len(per_object),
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

    def compute(self, progress: ProgressFn) -> dict[str, Any]:
        from nrp_core.mesh import make_shape
        from nrp_core.parts import find_parts

        t0 = time.perf_counter()
        q = make_shape(self.query.vertices, self.query.triangles, name=self.query.name)
        scene = [make_shape(t.vertices, t.triangles, name=t.name) for t in self.targets]
        res = _call_core(find_parts, q, scene if len(scene) > 1 else scene[0], k=(self.k or None),
                         progress=progress, cache_dir=self.cache_dir)
        get = (lambda key: res[key]) if isinstance(res, dict) else (lambda key: getattr(res, key))
        maps = np.atleast_2d(np.asarray(get("maps"), dtype=np.int64)).reshape(-1, self.query.n_vertices)
        K = maps.shape[0]
        tidx = np.asarray(get("target_index"), dtype=np.int64).reshape(-1) if _has(res, "target_index") else np.zeros(K, np.int64)
        conf = (np.asarray(get("confidence"), dtype=np.float32).reshape(K, -1) if _has(res, "confidence")
                else (maps >= 0).astype(np.float32))
        progress(1.0, "done")
        return {"maps": maps, "target_index": tidx, "confidence": conf,
                "scores": np.asarray(get("scores"), dtype=np.float64).reshape(-1), "seconds": time.perf_counter() - t0}

    def apply(self, context, result: dict[str, Any]) -> dict[str, Any]:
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


def _has(res, key: str) -> bool:
    return (key in res) if isinstance(res, dict) else hasattr(res, key)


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

    def compute(self, progress: ProgressFn) -> dict[str, Any]:
        from nrp_core import puzzle
        from nrp_core.mesh import make_shape

        t0 = time.perf_counter()
        shapes = [make_shape(p.vertices, p.triangles, name=p.name) for p in self.pieces]
        res = _call_core(puzzle.solve_puzzle, shapes, progress=progress, cache_dir=self.cache_dir)
        get = (lambda key: res[key]) if isinstance(res, dict) else (lambda key: getattr(res, key))
        progress(1.0, "done")
        return {"labels": [np.asarray(x, np.int64) for x in get("labels")], "pairs": dict(get("pairs")),
                "seconds": time.perf_counter() - t0}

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
