"""Transfer Vertex Groups: skin weights carried by group name, interpolated like any field.

The payload is the weights (n_source, G) float64 of the named groups, read on the main
thread; the worker interpolates them (:func:`nrp_core.transfer.transfer_field`); the main
thread assigns them to the target's groups of the same names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fields import AttributeTask
from .transfer import FieldTask, Payload, TransferData, gather


@dataclass(kw_only=True)
class GroupsPayload(Payload):
    """The source's vertex groups: ``groups`` (G names) and ``field`` (n_source, G) float64 weights."""

    groups: list[str]
    field: np.ndarray


def read_vertex_weights(ob, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(weights (n, G) float64, member (n, G) bool)`` of ``ob``'s vertex groups ``names``
    (a vertex outside a group: weight 0, not a member; a missing group: all 0). Main thread."""
    me = ob.data
    col = {ob.vertex_groups[nm].index: j for j, nm in enumerate(names) if ob.vertex_groups.get(nm) is not None}
    W = np.zeros((len(me.vertices), len(names)))
    M = np.zeros((len(me.vertices), len(names)), dtype=bool)
    if col:
        for v in me.vertices:
            for g in v.groups:
                j = col.get(g.group)
                if j is not None:
                    W[v.index, j] = g.weight
                    M[v.index, j] = True
    return W, M


def add_weights(vg, ids: np.ndarray, weights: np.ndarray) -> None:
    """Assign ``weights`` (k,) to vertices ``ids`` (k,) of vertex group ``vg``: one ``vg.add`` per
    distinct weight (REPLACE). Main thread."""
    if not len(ids):
        return
    w = np.asarray(weights, dtype=np.float32)
    order = np.argsort(w, kind="stable")
    w, ids = w[order], np.asarray(ids)[order]
    bounds = np.concatenate([[0], np.flatnonzero(np.diff(w)) + 1, [len(w)]]).tolist()
    ids, w = ids.tolist(), w.tolist()
    for a, b in zip(bounds[:-1], bounds[1:]):
        vg.add(ids[a:b], w[a], "REPLACE")


def vertex_group_names(src, name: str = "") -> list[str]:
    """``[name]``, or every vertex group of ``src`` when ``name`` is empty."""
    return [name] if name else [vg.name for vg in src.vertex_groups]


class VertexGroupsTask(FieldTask):
    """Vertex groups (skin weights) carried by name; the weights interpolated like any field.

    As Blender's Data Transfer (vertex group weights, by name) does: a group missing on
    the target is created; a matched vertex with a weight above 0 is assigned with it; a
    matched vertex already in the group gets its new weight even when that is 0; other
    vertices are not added. Unmatched target vertices keep what they had.
    """

    label = "Transfer Vertex Groups"

    @classmethod
    def source_problem(cls, src, options):
        if len(src.vertex_groups) == 0:
            return (
                f"'{src.name}' has no vertex groups. Fix: add one (Object Data properties > Vertex Groups > +) "
                "or weight-paint it, then run again"
            )
        name = (options or {}).get("group", "")
        if name and src.vertex_groups.get(name) is None:
            have = ", ".join(f"'{g.name}'" for g in list(src.vertex_groups)[:8])
            return f"'{src.name}' has no vertex group '{name}' (it has {have}). Fix: name one of them, or leave it empty for all"
        return None

    def read_payload(self, context, src) -> GroupsPayload:
        groups = vertex_group_names(src, self.options.get("group", ""))
        return GroupsPayload(groups=groups, field=read_vertex_weights(src, groups)[0])

    def write(self, ob, t, data: TransferData, result):
        groups, field = data.payload.groups, data.payload.field
        vals = np.clip(gather(t, result["pieces"][t.mesh.name], len(groups), field), 0.0, 1.0)  # NaN stays NaN
        old_w, old_m = read_vertex_weights(ob, groups)
        existed = [ob.vertex_groups.get(nm) is not None for nm in groups]
        active = ob.vertex_groups.active_index
        written = []

        def undo():
            for j, nm in reversed(written):
                vg = ob.vertex_groups.get(nm)
                if vg is None:
                    continue
                if not existed[j]:
                    ob.vertex_groups.remove(vg)
                    continue
                vg.remove(list(range(t.mesh.n)))
                ids = np.flatnonzero(old_m[:, j])
                add_weights(vg, ids, old_w[ids, j])
            if 0 <= active < len(ob.vertex_groups):
                ob.vertex_groups.active_index = active

        try:
            for j, nm in enumerate(groups):
                vg = ob.vertex_groups.get(nm) or ob.vertex_groups.new(name=nm)
                written.append((j, vg.name))
                w = vals[:, j]
                ok = np.isfinite(w)
                put = ok & ((w > 0) | old_m[:, j])
                ids = np.flatnonzero(put)
                add_weights(vg, ids, w[ids])
        except BaseException:
            undo()
            raise
        ob.data.update()
        return undo

    def message(self, data, n):
        groups = data.payload.groups
        what = f"vertex group '{groups[0]}'" if len(groups) == 1 else f"{len(groups)} vertex groups"
        return f"carried {what} to {n} mesh(es) ({data.precision} precision)"


def task_for_attribute(src, name: str) -> type[FieldTask]:
    """Transfer Attribute's task class: :class:`VertexGroupsTask` when ``name`` is a vertex group
    of ``src`` and no attribute is, else :class:`~.fields.AttributeTask`."""
    if (
        src is not None
        and src.type == "MESH"
        and name
        and src.data.attributes.get(name) is None
        and src.vertex_groups.get(name) is not None
    ):
        return VertexGroupsTask
    return AttributeTask
