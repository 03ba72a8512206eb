"""Local geodesic distances the method needs, computed only where needed.

- :func:`query_distances`: dense ``(n_q, n_q) float32`` geodesic distances on the query
  part, ``inf`` beyond ``delta`` (query parts are small: 4 bytes x n_q^2).
- :class:`DiscStore`: target discs of radius ``delta``, built lazily for the centres a
  stage asks for (:func:`nrp_core.geodesics.geodesic_discs`, exact shortest paths on the
  edge graph with shortcuts), kept as sorted ``centre * n + vertex`` keys so lookups
  are one vectorised ``searchsorted``.
"""

from __future__ import annotations

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.geodesics import geodesic_discs
from nrp_core.mesh.shape import Shape
from nrp_core.parts._pairs import row_lookup

MAX_DENSE_QUERY = 6000


def query_distances(query: Shape, delta: float) -> np.ndarray:
    """``(n_q, n_q) float32`` local geodesic distances (model units), ``inf`` beyond ``delta``."""
    n = query.n_vertices
    if n > MAX_DENSE_QUERY:
        raise NRPInputError(
            f"the query part has {n} vertices; find_parts keeps its local distances dense and allows "
            f"at most {MAX_DENSE_QUERY}. Fix: decimate the query part (Blender: Decimate modifier)."
        )
    d = geodesic_discs(query, delta).to_csr()
    out = np.full((n, n), np.inf, dtype=np.float32)
    rows = np.repeat(np.arange(n), np.diff(d.indptr))
    out[rows, d.indices] = d.data
    np.fill_diagonal(out, 0.0)
    return np.minimum(out, out.T)


class DiscStore:
    """Target discs ``{v : d_g(c, v) <= radius}`` for the centres requested so far.

    ``ensure(centres)`` builds the missing ones; ``lookup(u, v)`` gives ``float32``
    distances (``inf`` outside the disc of ``u``; ``u`` must be ensured); ``rows(c)``
    gives every (centre position, vertex, distance) entry of the discs of ``c``.
    Memory: 12 bytes per stored (centre, vertex) pair.
    """

    def __init__(self, shape: Shape, radius: float):
        self.shape = shape
        self.radius = float(radius)
        self.n = shape.n_vertices
        self._piece_of = np.full(self.n, -1, dtype=np.int64)
        self._keys: list[np.ndarray] = []
        self._vals: list[np.ndarray] = []
        self.built = 0
        self._start = np.zeros(self.n, dtype=np.int64)
        self._end = np.zeros(self.n, dtype=np.int64)
        self._cols = np.zeros(0, dtype=np.int64)  # buffer (capacity doubles); first _used rows valid
        self._dist = np.zeros(0, dtype=np.float32)
        self._used = 0

    def ensure(self, centres: np.ndarray) -> None:
        c = np.unique(np.asarray(centres, dtype=np.int64))
        c = c[self._piece_of[c] < 0]
        if c.size == 0:
            return
        m = geodesic_discs(self.shape, self.radius, centers=c).to_csr()
        rows = np.repeat(c, np.diff(m.indptr))
        keys = np.concatenate([rows * self.n + m.indices.astype(np.int64), c * self.n + c])
        vals = np.concatenate([m.data.astype(np.float32), np.zeros(c.size, np.float32)])
        order = np.argsort(keys, kind="stable")
        keys, vals = keys[order], vals[order]
        self._piece_of[c] = len(self._keys)
        self._keys.append(keys)
        self._vals.append(vals)
        self.built += c.size
        # per-centre rows (columns sorted) for the compiled lookup and for rows()
        lo = np.searchsorted(keys, c * self.n)
        hi = np.searchsorted(keys, (c + 1) * self.n)
        base = self._used
        self._start[c] = base + lo
        self._end[c] = base + hi
        need = base + keys.size
        if need > self._cols.size:  # amortised growth: no quadratic re-copying over many calls
            cap = max(need, 2 * self._cols.size)
            cols = np.empty(cap, dtype=np.int64)
            dist = np.empty(cap, dtype=np.float32)
            cols[:base] = self._cols[:base]
            dist[:base] = self._dist[:base]
            self._cols, self._dist = cols, dist
        self._cols[base:need] = keys % self.n
        self._dist[base:need] = vals
        self._used = need

    def lookup(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=np.int64)
        v = np.asarray(v, dtype=np.int64)
        if u.shape != v.shape:
            raise NRPInputError(
                f"internal: disc lookup with {u.shape} centres and {v.shape} vertices. Fix: report this as a bug."
            )
        out = np.full(u.shape, np.inf, dtype=np.float32)
        piece = self._piece_of[u]
        if np.any(piece < 0):
            raise NRPInputError("internal: disc lookup from a centre that was not built. Fix: report this as a bug.")
        if row_lookup is not None:
            row_lookup(self._start, self._end, self._cols, self._dist, u.ravel(), v.ravel(), out.reshape(-1))
            return out
        for p in np.unique(piece):
            sel = np.flatnonzero(piece == p)
            keys, vals = self._keys[p], self._vals[p]
            q = u[sel] * self.n + v[sel]
            at = np.minimum(np.searchsorted(keys, q), keys.size - 1)
            hit = keys[at] == q
            out[sel[hit]] = vals[at[hit]]
        return out

    def rows(self, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(pos (e,) int64 index into centres, vertex (e,) int64, dist (e,) float32)``."""
        c = np.asarray(centres, dtype=np.int64)
        self.ensure(c)
        lo, hi = self._start[c], self._end[c]
        cnt = hi - lo
        idx = np.repeat(lo - np.concatenate([[0], np.cumsum(cnt)[:-1]]), cnt) + np.arange(cnt.sum())
        return np.repeat(np.arange(c.size), cnt), self._cols[idx], self._dist[idx]
