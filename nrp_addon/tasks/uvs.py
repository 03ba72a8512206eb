"""Transfer UVs: the source's UV map carried onto each target, seams kept per face.

The payload is the source's UV map, (n_source_loops, 2) float64 per loop in Blender's loop
order, read on the main thread; the worker carries it onto every target piece
(:func:`nrp_core.transfer.uv.transfer_uvs`, one UV per sub-mesh corner); the main thread
writes it into the target's UV map of the same name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import mesh_io
from .transfer import Payload, Target, TransferData, TransferTask


@dataclass(kw_only=True)
class UVPayload(Payload):
    """The source's UV map ``name`` and its ``uv`` (n_source_loops, 2) float64."""

    name: str
    uv: np.ndarray


def target_loop_uvs(t: Target, pieces) -> np.ndarray:
    """``(n_loops, 2)`` float64 transferred UVs per loop of target ``t`` (NaN where none)."""
    out = np.full((len(t.mesh.corner_verts), 2), np.nan)
    for p, uv in pieces:
        out[p.loops] = uv[: len(p.loops)]
    return out


class UVsTask(TransferTask):
    label = "Transfer UVs"

    @classmethod
    def source_problem(cls, src, options):
        uvs = src.data.uv_layers
        if len(uvs) == 0 or (options is not None and not (options.get("uv_name") or uvs.active)):
            return f"'{src.name}' has no UV map. Fix: unwrap it first (Edit Mode > U > Smart UV Project)"
        return None

    def read_payload(self, context, src) -> UVPayload:
        me = src.data
        name = self.options.get("uv_name") or (me.uv_layers.active.name if me.uv_layers.active else "")
        return UVPayload(name=name, uv=mesh_io.read_uv(me, name))

    def transfer_piece(self, payload, source_shape, piece, points):
        from nrp_core.transfer.uv import transfer_uvs

        return transfer_uvs(piece.match, source_shape, piece.shape, payload.uv, points=points)

    def write(self, ob, t, data: TransferData, result):
        name = data.payload.name
        me = ob.data
        existed = me.uv_layers.get(name) is not None
        old = mesh_io.read_uv(me, name) if existed else None
        old_active = me.uv_layers.active.name if me.uv_layers.active else None
        vals = target_loop_uvs(t, result["pieces"][t.mesh.name])
        vals = np.where(np.isfinite(vals), vals, old if old is not None else 0.0)
        mesh_io.write_uv(me, name, vals)

        def undo():
            if existed:
                mesh_io.write_uv(me, name, old)
            elif me.uv_layers.get(name) is not None:
                me.uv_layers.remove(me.uv_layers[name])
            if old_active and me.uv_layers.get(old_active) is not None:
                me.uv_layers.active = me.uv_layers[old_active]

        return undo

    def message(self, data, n):
        return f"carried UV map '{data.payload.name}' to {n} mesh(es)"
