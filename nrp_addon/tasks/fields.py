"""Transfer Colours and Transfer Attribute: per-vertex values carried through the match.

The payload is a field (n_source, d) float64 read from the source on the main thread; the
worker interpolates it at surface points on every target piece
(:func:`nrp_core.transfer.transfer_field`); the main thread writes it as a colour attribute
or a POINT attribute, keeping the old values of unmatched vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nrp_core.errors import NRPInputError

from .. import colors, mesh_io
from .transfer import FieldTask, Payload, TransferData, gather


@dataclass(kw_only=True)
class FieldPayload(Payload):
    """A source attribute: its ``name``, ``field`` (n_source, d) float64 and Blender ``data_type``."""

    name: str
    field: np.ndarray
    data_type: str


def read_raw_color(attribute) -> np.ndarray:
    """A colour attribute's values as stored, flat float32 ``(n_elements * 4,)`` (main thread)."""
    buf = np.empty(len(attribute.data) * 4, dtype=np.float32)
    attribute.data.foreach_get("color", buf)
    return buf


class ColorsTask(FieldTask):
    label = "Transfer Colours"

    @classmethod
    def source_problem(cls, src, options):
        ca = src.data.color_attributes
        if len(ca) == 0 or (options is not None and not (options.get("color_name") or ca.active_color_name)):
            return (
                f"'{src.name}' has no colour attribute. Fix: paint one (Vertex Paint mode) or add one "
                "under Object Data properties > Color Attributes"
            )
        return None

    def read_payload(self, context, src) -> FieldPayload:
        name = self.options.get("color_name") or src.data.color_attributes.active_color_name
        field, data_type = mesh_io.read_color_attribute(src.data, name)
        return FieldPayload(name=name, field=field, data_type=data_type)

    def write(self, ob, t, data: TransferData, result):
        p = data.payload
        me = ob.data
        ca = me.color_attributes
        old = ca.get(p.name)
        keep = None
        if old is not None and old.domain == "POINT" and old.data_type == p.data_type:
            keep = mesh_io.read_color_attribute(me, p.name)[0]
        active, render = ca.active_color_name, ca.render_color_index
        snapshot = None if old is None else (old.domain, old.data_type, read_raw_color(old))
        vals = gather(t, result["pieces"][t.mesh.name], 4, p.field)
        base = keep if keep is not None else np.tile(colors.UNMATCHED.astype(np.float64), (t.mesh.n, 1))
        vals = np.where(np.isfinite(vals), vals, base)
        mesh_io.write_color_attribute(me, p.name, p.data_type, vals)

        def undo():
            a = ca.get(p.name)
            if a is not None:
                ca.remove(a)
            if snapshot is not None:
                dom, dt, raw = snapshot
                a = ca.new(name=p.name, type=dt, domain=dom)
                a.data.foreach_set("color", raw)
            if active and ca.get(active) is not None:
                ca.active_color = ca.get(active)
            if 0 <= render < len(ca):
                ca.render_color_index = render

        return undo

    def message(self, data, n):
        return f"carried colours '{data.payload.name}' to {n} mesh(es)"


class AttributeTask(FieldTask):
    """Any POINT attribute; integers and booleans are copied at vertex precision."""

    label = "Transfer Attribute"

    @classmethod
    def source_problem(cls, src, options):
        if options is None:  # the attribute is a property: only the run knows it
            return None
        name = options.get("attribute", "")
        if not name or name.startswith(".") or name in mesh_io.NRP_ATTRIBUTES or name == "position":
            return (
                f"'{name}' cannot be transferred. Fix: name a point attribute of the source mesh "
                "(not position, not nrp_*), e.g. a weight or a colour attribute, or a vertex group"
            )
        if src.data.attributes.get(name) is None and src.vertex_groups.get(name) is None:
            return (
                f"'{src.name}' has no attribute or vertex group '{name}'. Fix: pick one listed under Object Data "
                "properties > Attributes / Color Attributes / Vertex Groups"
            )
        return None

    def read_payload(self, context, src) -> FieldPayload:
        name = self.options.get("attribute", "")
        values, data_type = mesh_io.read_point_attribute(src.data, name)
        return FieldPayload(
            name=name,
            field=values.astype(np.float64),
            data_type=data_type,
            precision="vertex" if data_type in ("INT", "BOOLEAN") else None,
        )

    def write(self, ob, t, data: TransferData, result):
        p = data.payload
        me = ob.data
        old = me.attributes.get(p.name)
        snap = None
        if old is not None and old.domain == "POINT" and old.data_type in mesh_io.POINT_TYPES:
            snap = mesh_io.read_point_attribute(me, p.name)
        elif old is not None:
            raise NRPInputError(
                f"'{ob.name}' already has an attribute '{p.name}' of type {old.data_type}/"
                f"{old.domain}. Fix: rename or remove it first"
            )
        w = p.field.shape[1]
        vals = gather(t, result["pieces"][t.mesh.name], w, p.field)
        base = snap[0].astype(np.float64) if snap is not None and snap[0].shape[1] == w else np.zeros((t.mesh.n, w))
        vals = np.where(np.isfinite(vals), vals, base)
        if p.data_type == "INT":
            vals = np.rint(vals)
        mesh_io.write_point_attribute(me, p.name, p.data_type, vals)

        def undo():
            a = me.attributes.get(p.name)
            if a is not None:
                me.attributes.remove(a)
            if snap is not None:
                mesh_io.write_point_attribute(me, p.name, snap[1], snap[0])

        return undo

    def message(self, data, n):
        return f"carried '{data.payload.name}' to {n} mesh(es) ({data.precision} precision)"
