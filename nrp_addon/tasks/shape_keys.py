"""Transfer Edit: a source shape key (minus its reference key) carried to each target.

The payload is the edit as world offsets (n_source, 3) float64, read on the main thread
together with the reference key's world positions (the source is transferred on those); the
worker re-orients the offsets in each target's local frames
(:func:`nrp_core.transfer.transfer_field` with ``offsets=True``); the main thread writes them,
in the target's object space, as a shape key of the same name or as the ``nrp_edit``
FLOAT_VECTOR POINT attribute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nrp_core.errors import NRPInputError

from .. import mesh_io
from .transfer import Payload, TransferData, TransferTask, gather


@dataclass(kw_only=True)
class EditPayload(Payload):
    """The shape key ``name``, its ``field`` of world offsets (n_source, 3) float64, the ``output``
    ("SHAPE_KEY" or "ATTRIBUTE") and whether offsets scale with the local size ratio."""

    name: str
    field: np.ndarray
    output: str
    scale_by_size: bool


class EditTask(TransferTask):
    """A source shape key (minus its reference key) re-oriented in each target's local frames."""

    label = "Transfer Edit"

    @classmethod
    def source_problem(cls, src, options):
        me = src.data
        if me.shape_keys is None or len(me.shape_keys.key_blocks) < 2:
            return (
                f"'{src.name}' has no shape key to transfer. Fix: add one (Object Data > Shape Keys > +), "
                "sculpt the edit into it, and run again"
            )
        return None

    def read_payload(self, context, src) -> EditPayload:
        me = src.data
        name = self.options.get("shape_key") or (src.active_shape_key.name if src.active_shape_key else "")
        kb = me.shape_keys.key_blocks.get(name)
        if kb is None or kb == kb.relative_key:
            raise NRPInputError(
                f"'{name}' is not an edit shape key of '{src.name}' (the basis holds no edit). "
                "Fix: make the edited shape key active, or name it in the panel"
            )
        basis = mesh_io.rest_positions(src, kb.relative_key.name)
        output = self.options.get("output", "SHAPE_KEY")
        if output not in ("SHAPE_KEY", "ATTRIBUTE"):
            raise NRPInputError(f"unknown output '{output}'. Fix: use SHAPE_KEY or ATTRIBUTE")
        return EditPayload(
            name=kb.name,
            source_positions=basis,
            field=mesh_io.rest_positions(src, kb.name) - basis,  # world offsets
            output=output,
            scale_by_size=bool(self.options.get("scale_by_size", False)),
        )

    def target_positions(self, ob):
        return mesh_io.rest_positions(ob)

    def transfer_piece(self, payload, source_shape, piece, points):
        from nrp_core.transfer import transfer_field

        return transfer_field(
            piece.match,
            source_shape,
            piece.shape,
            payload.field,
            offsets=True,
            scale_by_size=payload.scale_by_size,
            points=points,
        )

    def write(self, ob, t, data: TransferData, result):
        p = data.payload
        world = np.nan_to_num(gather(t, result["pieces"][t.mesh.name], 3, None), nan=0.0)
        local = world @ np.linalg.inv(t.mesh.matrix[:3, :3]).T
        me = ob.data
        if p.output == "ATTRIBUTE":
            existed = me.attributes.get("nrp_edit")
            if existed is not None and (existed.data_type, existed.domain) != ("FLOAT_VECTOR", "POINT"):
                raise NRPInputError(
                    f"'{ob.name}' has an attribute 'nrp_edit' of another type. Fix: rename or remove it"
                )
            old = mesh_io.read_point_attribute(me, "nrp_edit")[0] if existed is not None else None
            mesh_io.write_point_attribute(me, "nrp_edit", "FLOAT_VECTOR", local)

            def undo():
                if old is None:
                    me.attributes.remove(me.attributes["nrp_edit"])
                else:
                    mesh_io.write_point_attribute(me, "nrp_edit", "FLOAT_VECTOR", old)

            return undo
        created_basis = me.shape_keys is None
        if created_basis:
            ob.shape_key_add(name="Basis", from_mix=False)
        kb = me.shape_keys.key_blocks.get(p.name)
        old = None
        if kb is not None:
            old = np.empty(t.mesh.n * 3, np.float32)
            kb.data.foreach_get("co", old)
        else:
            kb = ob.shape_key_add(name=p.name, from_mix=False)
        basis = np.empty(t.mesh.n * 3, np.float32)
        kb.relative_key.data.foreach_get("co", basis)
        kb.data.foreach_set("co", (basis.reshape(-1, 3) + local).astype(np.float32).reshape(-1))
        key_name = kb.name
        me.update()

        def undo():
            blocks = me.shape_keys.key_blocks
            if old is not None:
                blocks[key_name].data.foreach_set("co", old)
            else:
                ob.shape_key_remove(blocks[key_name])
                if created_basis:
                    ob.shape_key_clear()
            me.update()

        return undo

    def message(self, data, n):
        p = data.payload
        what = f"shape key '{p.name}'" if p.output == "SHAPE_KEY" else "attribute nrp_edit"
        return f"carried the edit '{p.name}' to {n} mesh(es) as {what}"
