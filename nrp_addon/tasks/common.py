"""Helpers shared by Match, Find Parts and Solve Puzzle: the selection, reading the meshes,
and writing the ``nrp_*`` attributes of docs/contracts.md on every object at once.

Everything here runs on the main thread (it reads or writes bpy) except :func:`mesh_tuple`.
"""

from __future__ import annotations

from typing import Any

from nrp_core.errors import NRPInputError
from nrp_core.mesh import MAX_VERTICES

from .. import mesh_io
from ..mesh_io import MeshArrays, type_phrase

#: Largest mesh (vertices) each method accepts from the add-on. Match takes the core's limit
#: (large pairs are matched on proxies); above the others' a run takes many minutes in the
#: UI. The message tells the user to decimate or use the command line.
VERTEX_LIMITS = {"match": MAX_VERTICES, "parts": 100_000, "puzzle": 100_000}


def vertex_limit(method: str) -> int:
    """The largest vertex count ``method`` ("match", "parts", "puzzle") accepts in Blender."""
    return VERTEX_LIMITS[method]


def selection_problem(context, *, need_active: bool, min_count: int, what: str) -> str | None:
    """Why the selection cannot run ``what`` (the poll message), or None when it can."""
    if context.mode != "OBJECT":
        return (
            "NRP works in Object Mode (mesh data cannot be read or written in Edit Mode). "
            "Fix: press Tab to return to Object Mode"
        )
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


def active_and_others(context, **selection) -> tuple[Any, list]:
    """``(active object, [the other selected objects, by name])``; :class:`NRPInputError` with
    :func:`selection_problem`'s text (``selection``: its keyword arguments) when it does not fit."""
    problem = selection_problem(context, **selection)
    if problem:
        raise NRPInputError(problem)
    active = context.active_object
    others = sorted((o for o in context.selected_objects if o != active), key=lambda o: o.name)
    return active, others


def read_meshes(context, objects, method: str) -> list[MeshArrays]:
    """The world-space geometry of ``objects`` (evaluated modifiers applied), each checked
    against :func:`vertex_limit` and for writable ``nrp_*`` attributes; raises ``NRPInputError``."""
    dg = context.evaluated_depsgraph_get()
    limit = vertex_limit(method)
    out = []
    for ob in objects:
        n = len(ob.data.vertices)
        if n > limit:
            raise NRPInputError(
                f"'{ob.name}' has {n:,} vertices; {method.title()} accepts up to {limit:,} in Blender "
                f"(above that a run takes many minutes). Fix: add a Decimate modifier (ratio about "
                f"{max(limit / n * 0.9, 0.01):.2f}) and apply it to a copy, or run 'nrp {method}' from the command line."
            )
        arrays = mesh_io.read_object(ob, dg)
        mesh_io.check_writable(ob)
        out.append(arrays)
    return out


def notes_of(meshes: list[MeshArrays]) -> list[str]:
    """Every note the reading of ``meshes`` left (evaluated modifiers, unapplied transforms)."""
    return [n for m in meshes for n in m.notes]


def mesh_tuple(m: MeshArrays) -> tuple:
    """``(name, vertices (n, 3) float64, triangles (m, 3) int64)``: a mesh as :mod:`nrp_core.scene_calls` takes it."""
    return (m.name, m.vertices, m.triangles)


def write_results(context, per_object: dict[str, dict[str, Any]], method: str) -> list[str]:
    """Write the ``nrp_*`` results on every object of ``per_object`` ({name: keyword arguments of
    :func:`nrp_addon.mesh_io.write_results`, ``method`` optional}); returns the names written.

    Every object is checked first (still there, in Object Mode, same vertex count as
    ``match``); on a failure half-way every object is restored from its snapshot.
    """
    objs = []
    for name, res in per_object.items():
        ob = context.scene.objects.get(name) or None
        if ob is None or ob.type != "MESH":
            raise NRPInputError(
                f"'{name}' was deleted or renamed while NRP was running; nothing was written. Fix: run it again."
            )
        if ob.mode == "EDIT":
            raise NRPInputError(
                f"'{name}' was switched to Edit Mode while NRP was running; nothing was written. "
                "Fix: press Tab to return to Object Mode and run it again."
            )
        if len(ob.data.vertices) != len(res["match"]):
            raise NRPInputError(
                f"'{name}' was edited while NRP was running ({len(ob.data.vertices)} vertices now, "
                f"{len(res['match'])} before); nothing was written. Fix: run it again."
            )
        objs.append((ob, res))
    snaps = [(ob, mesh_io.snapshot(ob)) for ob, _ in objs]
    try:
        for ob, res in objs:
            res = dict(res)
            mesh_io.write_results(ob, method=res.pop("method", method), **res)
    except BaseException:
        for ob, snap in snaps:
            mesh_io.restore(ob, snap)
        raise
    return [ob.name for ob, _ in objs]
