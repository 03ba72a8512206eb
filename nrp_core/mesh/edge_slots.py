"""The two triangles on each edge of a triangle mesh, as edge slots.

Slot ``k * m + f`` (``m`` faces) is the edge of face ``f`` that runs from its corner ``k`` to
its corner ``k + 1`` (mod 3), i.e. ``F.reshape(-1, order="F")`` to ``F[:, [1, 2, 0]]`` alike.
"""

from __future__ import annotations

import numpy as np


def slot_ends(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(start (3m,), end (3m,)) int64``: the vertex each edge slot of ``faces (m, 3)`` runs from and to."""
    F = np.asarray(faces, np.int64).reshape(-1, 3)
    return F.reshape(-1, order="F"), F[:, [1, 2, 0]].reshape(-1, order="F")


def paired_slots(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """``(s1 (e,), s2 (e,)) int64``: the two slots of each edge that exactly two triangles of
    ``faces (m, 3)`` share (vertex ids below ``n_vertices``); edges of one or of three and
    more triangles are left out. Face ``s % m``, corner ``s // m``."""
    start, end = slot_ends(faces)
    if start.size == 0:
        return start, start
    n = int(max(n_vertices, int(start.max()) + 1))
    key = np.minimum(start, end) * n + np.maximum(start, end)
    order = np.argsort(key, kind="stable")
    _, first, counts = np.unique(key[order], return_index=True, return_counts=True)
    shared = first[counts == 2]  # the two slots of such an edge are adjacent in the order
    return order[shared], order[shared + 1]
