"""The sparse isometric-consistency matrix K (Tam et al. 2014, Eqns 1-3), never dense |C| x |C|.

For correspondences ``a = (q_i, t_u)``, ``b = (q_j, t_v)``:
``k_ab = min(dq/dt, dt/dq)`` with ``dq = d_g(q_i, q_j)``, ``dt = d_g(t_u, t_v)``;
``K(a, b) = ((k_ab - c0) / (1 - c0))^2`` when ``a != b``, ``k_ab >= c0``,
``q_j in disc(q_i)`` and ``t_v in disc(t_u)`` (radius ``delta``), else 0.

Construction: only query pairs inside one disc are enumerated, each with the product of
their candidate lists, in chunks of ~4M pairs; a Euclidean test (``|x_u - x_v| <= delta``
is implied by ``dt <= delta``) discards most before the geodesic lookup.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from nrp_core.parts._pairs import euclidean_pairs
from nrp_core.parts.discs import DiscStore

_CHUNK = 4_000_000


def consistency_matrix(
    cq: np.ndarray,
    ct: np.ndarray,
    dq_dense: np.ndarray,
    store: DiscStore,
    target_xyz: np.ndarray,
    delta: float,
    c0: float,
    pair_mask: np.ndarray | None = None,
    use_numba: bool = True,
) -> sp.csr_matrix:
    """``(|C|, |C|) float64`` symmetric CSR K with zero diagonal.

    ``cq``/``ct`` ``(|C|,) int64``: query / target vertex of each correspondence;
    ``dq_dense``: from :func:`nrp_core.parts.discs.query_distances`; ``store``: target
    discs of radius ``delta`` (built here for ``ct`` as needed); ``target_xyz (n_t, 3)``;
    ``pair_mask``: optional symmetric ``(n_q, n_q) bool``, query pairs allowed to link.
    """
    cq = np.asarray(cq, dtype=np.int64)
    ct = np.asarray(ct, dtype=np.int64)
    n_c = cq.size
    if n_c == 0:
        return sp.csr_matrix((0, 0))
    store.ensure(ct)
    perm = np.argsort(cq, kind="stable")
    uq, start, count = np.unique(cq[perm], return_index=True, return_counts=True)
    sub = dq_dense[np.ix_(uq, uq)]
    allowed = np.isfinite(sub) if pair_mask is None else np.isfinite(sub) & pair_mask[np.ix_(uq, uq)]
    ii, jj = np.nonzero(np.triu(allowed, 1))
    dq_pair = sub[ii, jj]
    combos = count[ii] * count[jj]
    rows_out, cols_out, vals_out = [], [], []
    fast = euclidean_pairs(ii, jj, start, count, perm, ct, target_xyz, delta * delta) if use_numba else None
    chunks = [] if fast is None else [fast]
    if fast is None:
        cum = np.cumsum(combos)
        lo = 0
        while lo < ii.size:
            base = int(cum[lo - 1]) if lo else 0
            hi = max(int(np.searchsorted(cum, base + _CHUNK, side="right")), lo + 1)
            pi, pj, pc = ii[lo:hi], jj[lo:hi], combos[lo:hi]
            tot = int(pc.sum())
            p = np.repeat(np.arange(hi - lo), pc)
            loc = np.arange(tot) - np.repeat(np.cumsum(pc) - pc, pc)
            cj = count[pj][p]
            a = perm[start[pi][p] + loc // cj]
            b = perm[start[pj][p] + loc % cj]
            tu, tv = ct[a], ct[b]
            diff = target_xyz[tu] - target_xyz[tv]
            ok = (np.einsum("ij,ij->i", diff, diff) <= delta * delta) & (tu != tv)
            chunks.append((a[ok], b[ok], p[ok] + lo))
            lo = hi
    for a, b, p in chunks:
        tu, tv = ct[a], ct[b]
        dt = store.lookup(tu, tv).astype(np.float64)
        dqp = dq_pair[p].astype(np.float64)
        fin = np.isfinite(dt)
        a, b, dt, dqp = a[fin], b[fin], dt[fin], dqp[fin]
        k = np.minimum(dqp / dt, dt / dqp)
        keep = k >= c0
        rows_out.append(a[keep])
        cols_out.append(b[keep])
        vals_out.append(((k[keep] - c0) / (1.0 - c0)) ** 2)
    if rows_out:
        r = np.concatenate(rows_out)
        c = np.concatenate(cols_out)
        v = np.concatenate(vals_out)
    else:
        r = c = np.zeros(0, np.int64)
        v = np.zeros(0)
    k_mat = sp.coo_matrix(
        (np.concatenate([v, v]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n_c, n_c)
    ).tocsr()
    k_mat.sum_duplicates()
    return k_mat
