"""Local geodesic discs: for each centre, every vertex within geodesic radius ``delta``.

Metric
------
Exact shortest paths on :func:`nrp_core.geodesics.graph.edge_graph` (mesh edges plus
unfolded 2-ring shortcuts), i.e. radius-limited Dijkstra. Graph distances are upper
bounds of the polyhedral geodesic (see :mod:`nrp_core.geodesics.graph` for the bound);
the heat method underestimates instead, so a disc and the heat-distance ball of the same
radius differ only in a band at the boundary (tests/test_geodesics.py checks how narrow).
``shortcuts=False`` gives the plain edge graph, a looser upper bound.

Memory (never dense ``n x n``)
------------------------------
Centres are processed in blocks of nearby vertices (Morton order). For a block, one
multi-source bounded Dijkstra finds the *region* of vertices within ``delta`` of any
centre; every shortest path shorter than ``delta`` stays inside it, so per-centre
Dijkstra on the region's subgraph is exact. Each block keeps its region
(``int32``) and a CSR of local column indices (``uint16`` when the region has fewer than
65,536 vertices, else ``int32``) with distances quantised to ``uint16`` fractions of
``delta`` (error <= ``delta`` / 131,070; ``quantize=False`` keeps ``float32``).
So a stored (centre, vertex) pair costs **4 bytes** (6-8 otherwise), and the working
memory of the build is one block (``block x region`` float64, kept under ~64 MB).
Example: 100k vertices, ``delta = 0.1 sqrt(area)`` -> ~3,200 vertices per disc,
3.2e8 pairs, 1.25 GB stored. The build time is one scipy Dijkstra per centre, so ask
for the centres you need when you can.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from nrp_core.errors import NRPCancelled, NRPInputError
from nrp_core.geodesics.graph import edge_graph
from nrp_core.geodesics.heat import check_sources
from nrp_core.mesh.shape import Shape

_QMAX = 65535
_BLOCK_ELEMENTS = 8_000_000  # block x region float64 working array: 64 MB


def morton_order(points: np.ndarray) -> np.ndarray:
    """``(n,) int64`` permutation sorting ``(n, 3)`` points along a Z-order curve (21 bits/axis)."""
    p = np.asarray(points, dtype=np.float64)
    lo = p.min(axis=0)
    span = float(np.max(p.max(axis=0) - lo)) or 1.0
    q = np.clip(((p - lo) / span * (2**21 - 1)).astype(np.uint64), 0, 2**21 - 1)

    def spread(x: np.ndarray) -> np.ndarray:
        x = x & np.uint64(0x1FFFFF)
        x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
        x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
        x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
        x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
        return x

    code = spread(q[:, 0]) | (spread(q[:, 1]) << np.uint64(1)) | (spread(q[:, 2]) << np.uint64(2))
    return np.argsort(code, kind="stable").astype(np.int64)


@dataclass
class _Block:
    region: np.ndarray  # (r,) int32 sorted global vertex ids
    indptr: np.ndarray  # (b + 1,) int64
    cols: np.ndarray  # (nnz,) uint16 | int32, local ids into region, sorted per row
    vals: np.ndarray  # (nnz,) uint16 (quantised) | float32

    @property
    def nbytes(self) -> int:
        return self.region.nbytes + self.indptr.nbytes + self.cols.nbytes + self.vals.nbytes


class GeodesicDiscs:
    """The discs of radius ``radius`` around ``centers``; built by :func:`geodesic_discs`.

    Attributes: ``radius`` (model units), ``centers`` ``(c,) int64`` in the order given,
    ``n_vertices``. Distances come back as ``float32`` model units.
    """

    def __init__(self, n_vertices: int, radius: float, centers: np.ndarray, quantized: bool):
        self.n_vertices = int(n_vertices)
        self.radius = float(radius)
        self.centers = centers
        self.quantized = quantized
        self._blocks: list[_Block] = []
        self._block_of = np.full(centers.size, -1, dtype=np.int64)
        self._row_of = np.full(centers.size, -1, dtype=np.int64)
        self._pos_of_vertex = np.full(self.n_vertices, -1, dtype=np.int64)
        self._pos_of_vertex[centers] = np.arange(centers.size)

    # ------------------------------------------------------------------ building
    def _add_block(self, positions: np.ndarray, block: _Block) -> None:
        self._block_of[positions] = len(self._blocks)
        self._row_of[positions] = np.arange(positions.size)
        self._blocks.append(block)

    def _decode(self, vals: np.ndarray) -> np.ndarray:
        if self.quantized:
            return vals.astype(np.float32) * np.float32(self.radius / _QMAX)
        return vals.astype(np.float32, copy=False)

    def _position(self, center: int) -> int:
        if not (0 <= center < self.n_vertices) or self._pos_of_vertex[center] < 0:
            raise NRPInputError(
                f"vertex {center} is not a disc centre. Fix: pass one of discs.centers "
                "(or build the discs for all vertices)."
            )
        return int(self._pos_of_vertex[center])

    # ------------------------------------------------------------------ access
    @property
    def nnz(self) -> int:
        """Stored (centre, vertex) pairs, centres included (distance 0)."""
        return int(sum(b.indptr[-1] for b in self._blocks))

    @property
    def nbytes(self) -> int:
        """Bytes held by the disc storage (all blocks plus the index maps)."""
        return int(
            sum(b.nbytes for b in self._blocks)
            + self._block_of.nbytes
            + self._row_of.nbytes
            + self._pos_of_vertex.nbytes
            + self.centers.nbytes
        )

    def sizes(self) -> np.ndarray:
        """``(c,) int64`` number of vertices in each centre's disc (itself included)."""
        out = np.empty(self.centers.size, dtype=np.int64)
        for b, positions in zip(self._blocks, self._positions_by_block()):
            out[positions] = np.diff(b.indptr)
        return out

    def disc(self, center: int) -> tuple[np.ndarray, np.ndarray]:
        """``(indices (s,) int64 ascending, distances (s,) float32)`` of one centre's disc."""
        pos = self._position(int(center))
        b = self._blocks[self._block_of[pos]]
        r = self._row_of[pos]
        lo, hi = b.indptr[r], b.indptr[r + 1]
        return b.region[b.cols[lo:hi].astype(np.int64)].astype(np.int64), self._decode(b.vals[lo:hi])

    def distance(self, centers: np.ndarray, vertices: np.ndarray) -> np.ndarray:
        """Vectorised lookup: ``(p,) float32`` distance per (centre, vertex) pair, inf outside.

        Cost: per block touched by the queries, one pass over that block's entries
        (a few ms per block), so batch queries rather than calling it per pair.
        """
        c = np.atleast_1d(np.asarray(centers, dtype=np.int64))
        v = np.atleast_1d(np.asarray(vertices, dtype=np.int64))
        c, v = np.broadcast_arrays(c, v)
        c, v = c.ravel(), v.ravel()
        if np.any((c < 0) | (c >= self.n_vertices)) or np.any(
            self._pos_of_vertex[np.clip(c, 0, self.n_vertices - 1)] < 0
        ):
            raise NRPInputError("some query centres are not disc centres. Fix: query vertices in discs.centers.")
        if np.any((v < 0) | (v >= self.n_vertices)):
            raise NRPInputError(f"query vertices must lie in [0, {self.n_vertices}). Fix: pass internal vertex ids.")
        out = np.full(c.size, np.inf, dtype=np.float32)
        pos = self._pos_of_vertex[c]
        blk = self._block_of[pos]
        for bi in np.unique(blk):  # loop over blocks (hundreds), vectorised inside
            sel = np.flatnonzero(blk == bi)
            b = self._blocks[bi]
            r = len(b.region)
            loc = np.searchsorted(b.region, v[sel])
            inreg = (loc < r) & (b.region[np.minimum(loc, r - 1)] == v[sel])
            rows = self._row_of[pos[sel]]
            # global key of every stored entry of this block: row * r + local col
            row_ids = np.repeat(np.arange(b.indptr.size - 1, dtype=np.int64), np.diff(b.indptr))
            keys = row_ids * r + b.cols.astype(np.int64)
            q = rows * r + np.minimum(loc, r - 1)
            at = np.searchsorted(keys, q)
            hit = inreg & (at < keys.size) & (keys[np.minimum(at, keys.size - 1)] == q)
            out[sel[hit]] = self._decode(b.vals[at[hit]])
        return out

    def _positions_by_block(self) -> list[np.ndarray]:
        """For each block, the centre positions of its rows, in row order."""
        order = np.lexsort((self._row_of, self._block_of))
        bounds = np.searchsorted(self._block_of[order], np.arange(len(self._blocks) + 1))
        return [order[bounds[i] : bounds[i + 1]] for i in range(len(self._blocks))]

    def to_csr(self) -> sp.csr_matrix:
        """``(c, n)`` CSR float32 of all discs (row ``i`` = ``centers[i]``, sorted indices).

        The centre's own entry (distance 0) is left out, so every stored entry is a
        neighbour; any other distance that quantises to 0 stays an explicit entry.
        Memory-heavy: 8 bytes per pair (float32 + int32 index) plus one block's
        temporaries, i.e. ~2x :attr:`nbytes`; at 100k vertices with ``delta = 0.1
        sqrt(area)`` that is ~2.5 GB. Prefer :meth:`disc` / :meth:`distance`.
        """
        sizes = self.sizes() - 1  # the centre is always in its own disc
        indptr = np.zeros(self.centers.size + 1, dtype=np.int64)
        indptr[1:] = np.cumsum(sizes)
        nnz = int(indptr[-1])
        idx_dtype = np.int32 if max(nnz, self.n_vertices) < 2**31 else np.int64
        indices = np.empty(nnz, dtype=idx_dtype)
        data = np.empty(nnz, dtype=np.float32)
        for b, positions in zip(self._blocks, self._positions_by_block()):
            lens = np.diff(b.indptr)
            glob = b.region[b.cols.astype(np.int64)].astype(np.int64)
            keep = glob != np.repeat(self.centers[positions], lens)
            kept_lens = lens - 1
            starts = np.zeros(lens.size, dtype=np.int64)
            starts[1:] = np.cumsum(kept_lens)[:-1]
            # kept entry e of block row k goes to indptr[positions[k]] + (e - starts[k])
            dst = np.repeat(indptr[positions] - starts, kept_lens) + np.arange(int(kept_lens.sum()), dtype=np.int64)
            indices[dst] = glob[keep]
            data[dst] = self._decode(b.vals[keep])
        return sp.csr_matrix((data, indices, indptr), shape=(self.centers.size, self.n_vertices))


def geodesic_discs(
    shape: Shape,
    radius: float,
    centers: np.ndarray | None = None,
    *,
    shortcuts: bool = True,
    quantize: bool = True,
    block_size: int | None = None,
    progress=None,
) -> GeodesicDiscs:
    """All vertices within geodesic ``radius`` (model units) of each centre.

    ``centers``: internal vertex ids (default: every vertex). ``progress``: optional
    callable ``progress(done_fraction)``; returning ``False`` cancels
    (:class:`~nrp_core.errors.NRPCancelled`). ``block_size``: centres per block (default
    sized so the block's dense working array stays under ~64 MB).
    See the module doc for the metric and the memory layout.
    """
    if not (np.isfinite(radius) and radius > 0):
        raise NRPInputError(
            f"disc radius must be a positive length, got {radius}. Fix: use e.g. 0.1 * shape.sqrt_area."
        )
    n = shape.n_vertices
    c_ids = np.arange(n, dtype=np.int64) if centers is None else check_sources(shape, centers, "centers")
    if np.unique(c_ids).size != c_ids.size:
        raise NRPInputError("disc centres contain duplicates. Fix: pass unique vertex ids (np.unique).")
    g = edge_graph(shape, shortcuts=shortcuts)
    discs = GeodesicDiscs(n, radius, c_ids, quantize)
    if block_size is None:
        # Blocks whose extent is ~half a disc radius keep the region (hence each
        # Dijkstra's working set) near 2x a disc: ~disc/12 centres per block; much larger
        # blocks grow the region, and with it every per-centre Dijkstra.
        area = shape.area if shape.area > 0 else 1.0
        est_disc = min(float(n), max(16.0, n * np.pi * radius**2 / area))
        cap = _BLOCK_ELEMENTS / min(float(n), 3.0 * est_disc)
        block_size = int(np.clip(min(est_disc / 12.0, cap), 16, 1024))
    block_size = max(1, int(block_size))

    order = morton_order(shape.vertices[c_ids])
    n_blocks = (order.size + block_size - 1) // block_size
    for k in range(n_blocks):
        positions = order[k * block_size : (k + 1) * block_size]
        positions = positions[np.argsort(c_ids[positions])]
        src = c_ids[positions]
        reach = dijkstra(g, directed=False, indices=src, limit=radius, min_only=True)
        region = np.flatnonzero(np.isfinite(reach))
        sub = g[region][:, region]
        d = dijkstra(sub, directed=False, indices=np.searchsorted(region, src), limit=radius)
        rows, cols = np.nonzero(d <= radius)
        vals = d[rows, cols]
        del d
        indptr = np.zeros(src.size + 1, dtype=np.int64)
        indptr[1:] = np.cumsum(np.bincount(rows, minlength=src.size))
        col_dtype = np.uint16 if region.size <= 65536 else np.int32
        if quantize:
            vals = np.rint(np.clip(vals / radius, 0.0, 1.0) * _QMAX).astype(np.uint16)
        else:
            vals = vals.astype(np.float32)
        discs._add_block(
            positions,
            _Block(region.astype(np.int32), indptr, cols.astype(col_dtype), vals),
        )
        if progress is not None and progress((k + 1) / n_blocks) is False:
            raise NRPCancelled("geodesic discs cancelled")
    return discs
