"""Diffusion pruning with source tracing ([TMRL14] as modified in Tam et al. 2014, Section 5.2).

``pi(a) = sum_b K(a, b) (+ K(a, a))`` ranks correspondences; a greedy pass accepts
locally consistent ones (:mod:`nrp_core.parts._greedy`), recording for each accepted
correspondence the single source it grew from; the largest single-source group is
returned.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from nrp_core.parts import _greedy


def query_disc_csr(dq_dense: np.ndarray) -> sp.csr_matrix:
    """``(n_q, n_q)`` CSR pattern of the query discs (finite entries of the dense distances)."""
    return sp.csr_matrix(np.isfinite(dq_dense))


def diffusion_prune(
    cq: np.ndarray,
    ct: np.ndarray,
    k_mat: sp.csr_matrix,
    qd: sp.csr_matrix,
    n_t: int,
    tol: float,
    diag: np.ndarray | None = None,
    seeded: np.ndarray | None = None,
    merge: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Largest single-source consistent group.

    Returns ``(group (g,) int64 indices into the correspondences, pi (|C|,) float64)``.
    ``diag``: optional ``(|C|,)`` diagonal of K (SHOT similarity in [0, 1], Section 6.2).
    ``seeded``: optional ``(|C|,) bool``, the current set while propagating: visited
    first and sharing one source, so proposals grow from good correspondences inside the part.
    """
    n_c = cq.size
    if n_c == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    pi = np.asarray(k_mat.sum(axis=1)).reshape(-1)
    if diag is not None:
        pi = pi + diag
    seeded = np.zeros(n_c, dtype=bool) if seeded is None else np.asarray(seeded, dtype=bool)
    order = np.lexsort((np.arange(n_c), -pi, ~seeded)).astype(np.int64)
    labels = np.full(n_c, -1, dtype=np.int64)
    _greedy.greedy(
        order,
        np.ascontiguousarray(cq, dtype=np.int64),
        np.ascontiguousarray(ct, dtype=np.int64),
        k_mat.indptr.astype(np.int64),
        k_mat.indices.astype(np.int64),
        qd.indptr.astype(np.int64),
        qd.indices.astype(np.int64),
        int(qd.shape[0]),
        int(n_t),
        float(tol),
        seeded,
        bool(merge),
        labels,
    )
    ok = labels >= 0
    if not ok.any():
        return np.zeros(0, np.int64), pi
    counts = np.bincount(labels[ok])
    best = int(np.argmax(counts))
    return np.flatnonzero(labels == best), pi
