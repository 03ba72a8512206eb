"""What every Transfer (colours, attributes, vertex groups, UVs, texture, edit) shares.

Selection: the ACTIVE mesh is the SOURCE (the one that holds the work); the other selected
meshes receive it, each through its own ``nrp_match`` (which maps its vertices to the
source's: the TARGET -> SOURCE direction a pull-back needs), so each must have been matched
to the source (``nrp_partner`` = the source's name), as Match (source active) and Find Parts
(query active) leave them. ``all_matches`` sends the source's work to every mesh in the scene
whose partner it is, selected or not: one call after Find Parts reaches every part found.

A target may hold several parts (Find Parts): each part (``nrp_part`` label) is transferred
on its own sub-mesh, so the surface-point refinement never mixes parts.

The steps (see :mod:`.base`): :meth:`TransferTask.read` (main thread) -> :class:`TransferData`
(the source's and targets' arrays and the subclass's :class:`Payload`);
:meth:`TransferTask.compute` (worker thread) -> ``{"pieces": {target name: [(Piece, values)]},
"seconds": float}``; :meth:`TransferTask.apply` (main thread) writes every target through the
subclass's :meth:`TransferTask.write`, all or nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.progress import reports_progress
from nrp_core.scene_calls import sub_progress

from .. import mesh_io
from .base import ProgressFn, Summary, Task, UndoFn, write_all
from .core_call import CacheChoice, core_call

PRECISION_ITEMS = [
    ("surface", "Surface", "Interpolate at surface points on the source (smooth; default)"),
    ("vertex", "Vertex", "Copy the value of the matched source vertex"),
]


@dataclass
class TransferMesh:
    """One object's arrays for transfer: world positions and polygons (Blender loop order)."""

    name: str
    vertices: np.ndarray  # (n, 3) float64 world
    corner_verts: np.ndarray  # (c,) int64
    loop_totals: np.ndarray  # (p,) int64
    matrix: np.ndarray  # (4, 4) float64 world matrix

    @property
    def n(self) -> int:
        return len(self.vertices)

    def shape(self):
        """The :class:`nrp_core.mesh.Shape` of these arrays (any thread)."""
        from nrp_core.mesh import make_shape

        return make_shape(self.vertices, (self.corner_verts, self.loop_totals), name=self.name)


@dataclass
class Target:
    """A receiving mesh and its match onto the source, as read from its attributes."""

    mesh: TransferMesh
    match: np.ndarray  # (n,) int64 source vertex per vertex, -1 none
    part: np.ndarray  # (n,) int64 part label, -1 none
    confidence: np.ndarray  # (n,) float32


@dataclass
class Piece:
    """One part of a target as its own sub-mesh."""

    verts: np.ndarray  # (k,) int64 target vertex ids
    loops: np.ndarray  # (c,) int64 target loop ids of the sub-mesh's corners, in its corner order
    shape: Any  # nrp_core.mesh.Shape of the sub-mesh
    match: np.ndarray  # (k,) int64 source vertex per sub-vertex


@dataclass(kw_only=True)
class Payload:
    """What a transfer carries, read from the source on the main thread (subclasses add fields).

    ``source_positions``: (n, 3) float64 world positions to transfer on instead of the
    evaluated mesh (Transfer Edit: its basis), None for the evaluated mesh; ``precision``:
    a precision the payload forces ("vertex" for integers), None for the operator's.
    """

    source_positions: np.ndarray | None = None
    precision: str | None = None


@dataclass
class TransferData:
    """What a transfer reads: the source and targets (by name), the precision ("surface" or
    "vertex"), the subclass's payload, the cache and the reading's notes."""

    source: TransferMesh
    targets: list[Target]
    precision: str
    payload: Payload
    cache: CacheChoice | None
    notes: list[str]


def read_transfer_mesh(context, ob, positions: np.ndarray | None = None) -> TransferMesh:
    """``ob``'s arrays (main thread): ``positions`` (n, 3) world, or the evaluated mesh's."""
    if positions is None:
        positions = mesh_io.read_object(ob, context.evaluated_depsgraph_get()).vertices
    cv, tot = mesh_io.read_polygons(ob.data)
    return TransferMesh(ob.name, positions, cv, tot, np.array(ob.matrix_world, dtype=np.float64))


def transfer_selection(context, all_matches: bool) -> tuple[Any, list]:
    """``(source object, [target objects, by name])`` or :class:`NRPInputError` saying what to fix."""
    hint = (
        "select the mesh(es) to receive, then Shift-click the source mesh so it is active "
        "(they must have been matched to it: Match or Find Parts with the source active)"
    )
    if context.mode != "OBJECT":
        raise NRPInputError("NRP works in Object Mode. Fix: press Tab to return to Object Mode")
    src = context.active_object
    if src is None or src.type != "MESH" or not src.select_get():
        raise NRPInputError(f"No active source mesh. Fix: {hint}")
    if all_matches:
        targets = [
            o
            for o in context.scene.objects
            if o.type == "MESH" and o != src and o.get("nrp_partner") == src.name and "nrp_match" in o.data.attributes
        ]
        if not targets:
            raise NRPInputError(
                f"No mesh in the scene is matched to '{src.name}'. Fix: run Match or Find Parts "
                f"with '{src.name}' active first"
            )
    else:
        targets = [o for o in context.selected_objects if o != src]
        if not targets:
            raise NRPInputError(f"Only the source '{src.name}' is selected. Fix: {hint}; or turn on 'All Matches'")
        for o in targets:
            if o.type != "MESH":
                raise NRPInputError(f"'{o.name}' is {mesh_io.type_phrase(o.type)}, not a mesh. Fix: {hint}")
            if "nrp_match" not in o.data.attributes or not o.get("nrp_partner"):
                raise NRPInputError(f"'{o.name}' has no match yet. Fix: run Match with '{src.name}' active first")
            if o.get("nrp_partner") != src.name:
                raise NRPInputError(
                    f"'{o.name}' was matched to '{o['nrp_partner']}', not to the active '{src.name}'. "
                    f"Fix: make '{o['nrp_partner']}' active, or run Match with '{src.name}' active"
                )
    for o in [src] + targets:
        if o.mode == "EDIT":
            raise NRPInputError(f"'{o.name}' is in Edit Mode. Fix: press Tab to return to Object Mode")
    return src, sorted(targets, key=lambda o: o.name)


def problem_of(fn, *args) -> str | None:
    """The text of the :class:`NRPInputError` ``fn(*args)`` raises, or None when it raises none."""
    try:
        fn(*args)
    except NRPInputError as exc:
        return str(exc)
    return None


def scene_all_matches(context) -> bool:
    """The panel's All Matches setting (False without scene settings)."""
    settings = getattr(context.scene, "nrp", None)
    return bool(getattr(settings, "transfer_all_matches", False))


def read_target(context, ob, n_source: int, positions: np.ndarray | None = None) -> Target:
    """``ob``'s arrays and its ``nrp_match`` / ``nrp_part`` / ``nrp_confidence`` (main thread)."""
    me = ob.data
    match = mesh_io.read_attribute(me, "nrp_match").astype(np.int64)
    if len(match) != len(me.vertices) or match.max(initial=-1) >= n_source:
        raise NRPInputError(
            f"'{ob.name}': its nrp_match does not fit the source (one of them was edited since "
            "matching). Fix: run Match (or Find Parts) again"
        )
    part = mesh_io.read_attribute(me, "nrp_part")
    part = np.where(match >= 0, 0, -1) if part is None else np.where(match >= 0, part.astype(np.int64), -1)
    conf = mesh_io.read_attribute(me, "nrp_confidence")
    conf = np.where(match >= 0, 1.0, 0.0).astype(np.float32) if conf is None else conf
    mesh = read_transfer_mesh(context, ob, positions)
    if len(mesh.loop_totals) == 0:  # nothing to carry onto: say so instead of finishing with no change
        raise NRPInputError(
            f"'{ob.name}' is a point cloud (no faces), but a transfer needs a surface to carry onto. "
            "Fix: reconstruct a surface first, or select a mesh with faces"
        )
    return Target(mesh, match, part, conf)


def split_pieces(t: Target) -> list[Piece]:
    """One sub-mesh per part label: the polygons whose corners all carry that label (any thread)."""
    from nrp_core.mesh import make_shape

    m = t.mesh
    starts = np.cumsum(m.loop_totals) - m.loop_totals  # first loop of each polygon; empty without polygons
    poly_of_loop = np.repeat(np.arange(len(m.loop_totals)), m.loop_totals)
    lab_c = t.part[m.corner_verts]
    # a polygon's label when all its corners agree, else -1
    lo = np.minimum.reduceat(lab_c, starts) if len(starts) else np.zeros(0, np.int64)
    hi = np.maximum.reduceat(lab_c, starts) if len(starts) else np.zeros(0, np.int64)
    plab = np.where(lo == hi, lo, -1)
    out = []
    for lab in np.unique(plab[plab >= 0]):
        polys = plab == lab
        loops = np.flatnonzero(polys[poly_of_loop])
        verts, inv = np.unique(m.corner_verts[loops], return_inverse=True)
        if len(verts) < 4:
            continue
        shape = make_shape(m.vertices[verts], (inv.reshape(-1), m.loop_totals[polys]), name=f"{m.name}:part{lab}")
        out.append(Piece(verts, loops, shape, t.match[verts]))
    return out


def gather(t: Target, pieces: list[tuple[Piece, Any]], width: int, fallback: np.ndarray | None) -> np.ndarray:
    """Per-vertex values ``(n, width)`` float64 of target ``t`` assembled from its pieces' values; NaN where none.

    ``fallback`` (n_source, width): matched vertices outside every piece (or dropped by the
    core's repairs) take the value of their matched source vertex (vertex precision)."""
    out = np.full((t.mesh.n, width), np.nan)
    for p, vals in pieces:
        out[p.verts] = np.asarray(vals, dtype=np.float64).reshape(len(p.verts), width)
    if fallback is not None:
        miss = ~np.all(np.isfinite(out), axis=1) & (t.match >= 0)
        out[miss] = fallback.reshape(len(fallback), width)[t.match[miss]]
    return out


class TransferTask(Task):
    """Shared machinery; subclasses read their payload, transfer it piece by piece and write it.

    Subclass hooks: :meth:`source_problem` and :meth:`read_payload` (main thread),
    :meth:`target_positions` (main thread), :meth:`transfer_piece` (worker thread, no bpy),
    :meth:`write` and :meth:`message` (main thread).
    """

    label = "Transfer"
    HINT = "select the mesh(es) to receive, then Shift-click the source mesh so it is active"

    def __init__(
        self, *, all_matches: bool = False, precision: str = "surface", cache: CacheChoice | None = None, **options
    ) -> None:
        if precision not in ("surface", "vertex"):
            raise NRPInputError(f"unknown precision '{precision}'. Fix: use 'surface' or 'vertex'.")
        self.all_matches, self.precision, self.cache, self.options = bool(all_matches), precision, cache, options

    @classmethod
    def poll_problem(cls, context) -> str | None:
        return cls.input_problem(context)

    @classmethod
    def input_problem(cls, context, all_matches: bool | None = None, options: dict | None = None) -> str | None:
        """Why this transfer cannot run in ``context`` (the poll message, and the task's error), or None.

        ``all_matches`` / ``options`` None (a poll: the operator's properties are not known
        there): the selection passes when either All Matches setting would work, and only
        inputs no property can supply are checked (no UV map at all, no shape key, ...)."""
        if all_matches is None:
            wanted = scene_all_matches(context)
            problem = problem_of(transfer_selection, context, wanted)
            if problem and problem_of(transfer_selection, context, not wanted) is not None:
                return problem  # neither setting works
        else:
            problem = problem_of(transfer_selection, context, all_matches)
            if problem:
                return problem
        payload = cls.source_problem(context.active_object, options)
        if payload:  # the selection's problem first when there is one (its fix comes first)
            return problem or payload
        return None  # (a selection only the other All Matches setting fits: the run decides)

    @classmethod
    def source_problem(cls, src, options: dict | None) -> str | None:
        """What the source lacks for this transfer (``options`` None: only what no option can supply)."""
        return None

    # -- subclass hooks
    def read_payload(self, context, src) -> Payload:
        """Main thread: what the source carries, as plain data; raises ``NRPInputError``."""
        raise NotImplementedError

    def target_positions(self, ob) -> np.ndarray | None:
        """Main thread: (n, 3) world positions of target ``ob`` to transfer onto (None: its evaluated mesh)."""
        return None

    def transfer_piece(self, payload: Payload, source_shape, piece: Piece, points) -> Any:
        """Worker thread, no bpy: the payload carried onto ``piece`` (per sub-vertex or per sub-corner values)."""
        raise NotImplementedError

    def write(self, ob, target: Target, data: TransferData, result: dict[str, Any]) -> UndoFn:
        """Main thread: write ``result`` for ``target`` on ``ob``; return a function that undoes exactly that write."""
        raise NotImplementedError

    def message(self, data: TransferData, n: int) -> str:
        raise NotImplementedError

    # -- the steps
    def read(self, context) -> TransferData:
        problem = self.input_problem(context, all_matches=self.all_matches, options=self.options)
        if problem:
            raise NRPInputError(problem)
        src, targets = transfer_selection(context, self.all_matches)
        payload = self.read_payload(context, src)
        source = read_transfer_mesh(context, src, payload.source_positions)
        read = [read_target(context, o, source.n, self.target_positions(o)) for o in targets]
        notes = [
            f"'{o.name}' has an unapplied rotation/scale; transferred on its world-space shape"
            for o in [src] + targets
            if mesh_io.has_unapplied_transform(o)
        ]
        return TransferData(source, read, payload.precision or self.precision, payload, self.cache, notes)

    def compute(self, data: TransferData, progress: ProgressFn) -> dict[str, Any]:
        return core_call(self.transfer_pieces, {"data": data}, data.cache, takes_cache=False).run(progress=progress)

    @reports_progress  # ticks from deep inside (surface points of large meshes) reach the bar
    def transfer_pieces(self, data: TransferData, progress: ProgressFn) -> dict[str, Any]:
        """Worker thread, no bpy: ``{"pieces": {target name: [(Piece, values)]}, "seconds": float}``."""
        from nrp_core.transfer import surface_points_for

        t0 = time.perf_counter()
        src_shape = data.source.shape()
        out = {}
        for i, t in enumerate(data.targets):
            cb = sub_progress(progress, i, len(data.targets), f"{data.source.name} -> {t.mesh.name}")
            pieces = split_pieces(t)
            res = []
            for j, p in enumerate(pieces):
                cb(j / max(len(pieces), 1), f"part {j + 1} of {len(pieces)}")
                pts = surface_points_for(p.match, src_shape, p.shape, precision=data.precision)
                res.append((p, self.transfer_piece(data.payload, src_shape, p, pts)))
            out[t.mesh.name] = res
        progress(1.0, "done")
        return {"pieces": out, "seconds": time.perf_counter() - t0}

    def apply(self, context, data: TransferData, result: dict[str, Any]) -> Summary:
        objs = []
        for t in data.targets:
            ob = context.scene.objects.get(t.mesh.name)
            if ob is None or ob.type != "MESH" or len(ob.data.vertices) != t.mesh.n:
                raise NRPInputError(
                    f"'{t.mesh.name}' was deleted or edited while NRP was running; nothing was "
                    "written. Fix: run it again."
                )
            if ob.mode == "EDIT":
                raise NRPInputError(
                    f"'{t.mesh.name}' was switched to Edit Mode while NRP was running; nothing was "
                    "written. Fix: press Tab to return to Object Mode and run it again."
                )
            objs.append((ob, t))
        write_all(lambda ob=ob, t=t: self.write(ob, t, data, result) for ob, t in objs)
        matched = [float((t.match >= 0).mean()) for t in data.targets]
        confs = [float(t.confidence[t.match >= 0].mean()) if (t.match >= 0).any() else 0.0 for t in data.targets]
        return Summary(
            seconds=result["seconds"],
            matched_fraction=float(np.mean(matched)),
            mean_confidence=float(np.mean(confs)),
            objects=len(objs),
            message=self.message(data, len(objs)),
            notes=list(data.notes),
        )


class FieldTask(TransferTask):
    """Per-vertex values (n_source, d) interpolated at surface points (:func:`nrp_core.transfer.transfer_field`)."""

    def transfer_piece(self, payload, source_shape, piece, points):
        from nrp_core.transfer import transfer_field

        return transfer_field(piece.match, source_shape, piece.shape, payload.field, points=points)
