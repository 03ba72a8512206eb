"""Deformation Report: how each selected matched mesh moved into its partner.

read (main thread) -> :class:`DeformData` (each pair's world geometry and the source's
``nrp_match``); compute (worker thread) -> {source name:
:class:`nrp_core.deform.DeformationReport`}; apply (main thread) -> on each source,
``nrp_displacement`` (FLOAT, POINT, model units, 0 where unmatched) and ``nrp_deform_color``
(FLOAT_COLOR, POINT: :func:`nrp_core.palette.heat_colors`, blue = still, red = the largest
displacement or the tolerance, grey unmatched), and the panel's summary line.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.palette import heat_colors

from .. import mesh_io
from ..mesh_io import MeshArrays
from .base import ProgressFn, Summary, Task, UndoFn, write_all

#: (name, (data_type, domain)) of what the report writes on each source
DEFORM_ATTRIBUTES = (("nrp_displacement", ("FLOAT", "POINT")), ("nrp_deform_color", ("FLOAT_COLOR", "POINT")))


@dataclass
class DeformPair:
    """One matched mesh and its partner, world space: ``match`` (n_source,) int64 partner vertex per
    source vertex (-1 none); ``confidence``: the source's mean ``nrp_confidence`` over matched vertices."""

    source: MeshArrays
    partner: MeshArrays
    match: np.ndarray
    confidence: float


@dataclass
class DeformData:
    """What the report reads: the pairs (by source name), ``align`` ("none", "rigid", "similarity"),
    ``tolerance`` in scene units (0: no verdict), the reading's notes."""

    pairs: list[DeformPair]
    align: str
    tolerance: float
    notes: list[str]


def read_pair(context, o, dg) -> DeformPair:
    """The matched mesh ``o`` and its partner (``nrp_partner``) as a :class:`DeformPair` (main thread)."""
    p = context.scene.objects.get(o["nrp_partner"])
    if p is None or p.type != "MESH":
        raise NRPInputError(
            f"'{o.name}' was matched to '{o['nrp_partner']}', which is not in the scene. Fix: run Match again"
        )
    for ob in (o, p):
        if ob.mode == "EDIT":
            raise NRPInputError(f"'{ob.name}' is in Edit Mode. Fix: press Tab to return to Object Mode")
    match = mesh_io.read_attribute(o.data, "nrp_match").astype(np.int64)
    if match.max(initial=-1) >= len(p.data.vertices):
        raise NRPInputError(
            f"'{o.name}': its match points past the end of '{p.name}' (edited since). Fix: run Match again"
        )
    for name, want in DEFORM_ATTRIBUTES:
        a = o.data.attributes.get(name)
        if a is not None and (a.data_type, a.domain) != want:
            raise NRPInputError(
                f"'{o.name}' has an attribute '{name}' of type {a.data_type}/{a.domain}. Fix: rename or remove it"
            )
    conf = mesh_io.read_attribute(o.data, "nrp_confidence")
    mean_conf = float(conf[match >= 0].mean()) if conf is not None and (match >= 0).any() else 0.0
    return DeformPair(mesh_io.read_object(o, dg), mesh_io.read_object(p, dg), match, mean_conf)


class DeformTask(Task):
    """How each selected matched mesh moved into its partner: ``nrp_displacement`` and a heat map."""

    label = "Deformation"
    method = "deform"
    HINT = "select the matched mesh(es) (after Match)"

    def __init__(self, align: str = "rigid", tolerance: float = 0.0) -> None:
        self.align, self.tolerance = align, float(tolerance)

    @classmethod
    def poll_problem(cls, context) -> str | None:
        from .common import selection_problem

        return selection_problem(context, need_active=False, min_count=1, what=cls.HINT)

    def read(self, context) -> DeformData:
        if context.mode != "OBJECT":
            raise NRPInputError("NRP works in Object Mode. Fix: press Tab to return to Object Mode")
        obs = [o for o in context.selected_objects if o.type == "MESH"]
        obs = [o for o in obs if "nrp_match" in o.data.attributes and o.get("nrp_partner")]
        if not obs:
            raise NRPInputError(
                "No selected mesh has a match yet. Fix: run NRP > Match first, then select the matched mesh(es)"
            )
        dg = context.evaluated_depsgraph_get()
        pairs = [read_pair(context, o, dg) for o in sorted(obs, key=lambda o: o.name)]
        return DeformData(pairs, self.align, self.tolerance, [])

    def compute(self, data: DeformData, progress: ProgressFn) -> dict[str, Any]:
        """``{"reports": {source name: DeformationReport}, "seconds": float}`` (any thread, no bpy)."""
        from nrp_core.deform import deformation_report
        from nrp_core.mesh import make_shape

        t0 = time.perf_counter()
        reports = {}
        for i, pair in enumerate(data.pairs):
            s, t = pair.source, pair.partner
            progress(i / len(data.pairs), f"{s.name} -> {t.name}")
            reports[s.name] = deformation_report(
                make_shape(s.vertices, s.triangles, name=s.name),
                make_shape(t.vertices, t.triangles, name=t.name),
                pair.match,
                align=data.align,
                tolerance=data.tolerance if data.tolerance > 0 else None,
            )
        progress(1.0, "done")
        return {"reports": reports, "seconds": time.perf_counter() - t0}

    def apply(self, context, data: DeformData, result: dict[str, Any]) -> Summary:
        def writer(name, rep):
            def write() -> UndoFn:
                ob = context.scene.objects.get(name)
                if ob is None or len(ob.data.vertices) != len(rep.magnitude):
                    raise NRPInputError(
                        f"'{name}' was deleted or edited while NRP was running; nothing was written. Fix: run it again."
                    )
                return write_deformation(ob, rep, data.tolerance)

            return write

        write_all(writer(name, rep) for name, rep in result["reports"].items())
        reps = list(result["reports"].values())
        first = reps[0]
        mag = first.summary["magnitude"]
        line = (
            f"'{first.summary['source']}': displacement mean {mag.get('mean', 0):.3g}, p95 {mag.get('p95', 0):.3g}, "
            f"max {mag.get('max', 0):.3g}"
        )
        if first.tolerance is not None:
            tol = first.tolerance
            line += f"; tolerance {tol['tolerance']:.3g}: " + (
                "passed" if tol["passed"] else f"{tol['n_failed']} vertices over"
            )
        context.scene.nrp.last_deform_summary = line
        return Summary(
            seconds=result["seconds"],
            matched_fraction=float(np.mean([r.summary["matched_fraction"] for r in reps])),
            mean_confidence=float(np.mean([p.confidence for p in data.pairs])),
            objects=len(reps),
            message=line,
            notes=list(data.notes),
        )


def write_deformation(ob, rep, tolerance: float) -> UndoFn:
    """Write ``rep`` (a :class:`nrp_core.deform.DeformationReport`) on ``ob``; return its undo (main thread).

    The heat map's top is ``tolerance`` when above 0, else the largest finite displacement."""
    me = ob.data
    snap = {
        n: (mesh_io.read_point_attribute(me, n) if me.attributes.get(n) is not None else None)
        for n, _ in DEFORM_ATTRIBUTES
    }
    ca = me.color_attributes
    active = ca.active_color_name
    mag = rep.magnitude
    vmax = tolerance if tolerance > 0 else float(np.nanmax(mag)) if np.isfinite(mag).any() else 1.0
    mesh_io.write_point_attribute(me, "nrp_displacement", "FLOAT", np.nan_to_num(mag, nan=0.0)[:, None])
    mesh_io.write_color_attribute(me, "nrp_deform_color", "FLOAT_COLOR", heat_colors(mag, vmax))
    ob["nrp_deform_summary"] = str({k: rep.summary["magnitude"].get(k) for k in ("mean", "p95", "max")})

    def undo():
        for n, s in snap.items():
            a = me.attributes.get(n)
            if a is not None:
                me.attributes.remove(a)
            if s is not None:
                mesh_io.write_point_attribute(me, n, s[1], s[0])
        if active and ca.get(active) is not None:
            ca.active_color = ca.get(active)
        if "nrp_deform_summary" in ob.keys():
            del ob["nrp_deform_summary"]

    return undo
