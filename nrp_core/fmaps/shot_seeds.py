"""Initial functional maps from SHOT nearest neighbours, for the full matcher's candidate pool.

The spectral candidates of :mod:`nrp_core.fmaps.full` (WKS solves and ZoomOut sign starts)
all start from intrinsic, symmetric information; on some pose pairs none of them lands in
the basin of the right map. SHOT is extrinsic and local, and its reference frame is
right-handed, so its nearest neighbours are noisy but not mirror-symmetric. A SHOT
nearest-neighbour map projected on a few basis functions (8-20) is a smooth, roughly right
map that ZoomOut then sharpens.

Everything runs on farthest-point samples (``samples1``, ``samples2``), so the cost does not
grow with the mesh: SHOT of ``len(samples)`` centres and one brute-force nearest-neighbour
search between two sample sets.
"""

from __future__ import annotations

import numpy as np

from nrp_core.descriptors.shot import shot
from nrp_core.mesh.shape import Shape

#: default seeds: (SHOT radius x sqrt(area) of each shape, number of basis functions, fraction of
#: the most distinctive matches kept (Lowe's ratio); 1.0 keeps all)
DEFAULT_SEEDS: tuple[tuple[float, int, float], ...] = (
    (0.06, 8, 1.0),
    (0.06, 20, 1.0),
    (0.06, 20, 0.3),
    (0.1, 12, 0.3),
    (0.1, 20, 1.0),
)


def shot_on_samples(shape: Shape, samples: np.ndarray, radius: float) -> np.ndarray:
    """``(len(samples), 352) float64`` SHOT of the sample vertices, support ``radius * sqrt(area)``
    (neighbours from the whole mesh); zero rows where the support is too small."""
    return np.asarray(
        shot(shape, radius=float(radius), units="sqrt_area", indices=np.asarray(samples, np.int64)), dtype=np.float64
    )


def two_nearest_ratio(query: np.ndarray, data: np.ndarray, block: int = 2048) -> tuple[np.ndarray, np.ndarray]:
    """Nearest row of ``data (N, d)`` for each row of ``query (Q, d)`` and Lowe's ratio.

    Returns ``(index (Q,) int64, ratio (Q,) float64)``, ratio = distance to the nearest /
    distance to the second nearest (low = distinctive). Brute force with BLAS, in blocks.
    """
    idx = np.zeros(query.shape[0], dtype=np.int64)
    ratio = np.ones(query.shape[0], dtype=np.float64)
    if data.shape[0] < 2:  # one data row: it is every query's nearest, with no second to compare
        return idx, ratio
    dn = np.einsum("ij,ij->i", data, data)
    for b0 in range(0, query.shape[0], block):
        q = query[b0 : b0 + block]
        d2 = np.maximum(dn[None, :] - 2.0 * (q @ data.T) + np.einsum("ij,ij->i", q, q)[:, None], 0.0)
        two = np.argpartition(d2, 1, axis=1)[:, :2]
        rows = np.arange(q.shape[0])[:, None]
        dd = d2[rows, two]
        order = np.argsort(dd, axis=1)
        two, dd = np.take_along_axis(two, order, 1), np.take_along_axis(dd, order, 1)
        idx[b0 : b0 + block] = two[:, 0]
        ratio[b0 : b0 + block] = np.sqrt(dd[:, 0]) / np.maximum(np.sqrt(dd[:, 1]), 1e-12)
    return idx, ratio


def sample_descriptors(
    source: Shape, target: Shape, samples1: np.ndarray, samples2: np.ndarray, radii
) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """SHOT of both shapes' samples per support radius: ``{radius: (D1 (s1, 352), D2 (s2, 352))}``."""
    return {float(r): (shot_on_samples(source, samples1, r), shot_on_samples(target, samples2, r)) for r in radii}


def shot_agreement(T_samples: np.ndarray, by_radius: dict[float, tuple[np.ndarray, np.ndarray]]) -> float:
    """Mean cosine similarity in [-1, 1] between the SHOT of each source sample and of its image
    (higher is better; the part-to-whole matcher's :func:`nrp_core.fmaps.shot_pairs.shot_agreement`
    is a median descriptor distance, lower is better).

    ``T_samples (s1,) int64``: for each source sample, the index of its image among the
    target samples; ``by_radius``: :func:`sample_descriptors`. Samples with an empty
    descriptor on either side are skipped; the radii are averaged. SHOT is extrinsic and
    right-handed, so it tells the face from the back of the head and the toes from the
    heels, which a map rotated half a turn about the body axis (orientation-preserving,
    nearly isometric at coarse scale) confuses.
    """
    sims = []
    for D1, D2 in by_radius.values():
        a, b = D1, D2[T_samples]
        na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        ok = (na > 0) & (nb > 0)
        if ok.any():
            sims.append(float(np.mean(np.einsum("ij,ij->i", a[ok], b[ok]) / (na[ok] * nb[ok]))))
    return float(np.mean(sims)) if sims else 0.0


def shot_seed_maps(
    source: Shape,
    target: Shape,
    evecs1: np.ndarray,
    evecs2: np.ndarray,
    samples1: np.ndarray,
    samples2: np.ndarray,
    seeds=DEFAULT_SEEDS,
    descriptors: dict | None = None,
) -> list[tuple[tuple[float, int, float], np.ndarray]]:
    """Initial pull-back functional maps ``[(seed, C (k, k) float64), ...]`` from SHOT matches.

    ``evecs1 (n1, >=k)``, ``evecs2 (n2, >=k)``: the eigenbases of source and target;
    ``samples1``, ``samples2``: int64 sample vertex indices. For each seed ``(radius, k,
    keep)``: every source sample goes to the target sample with the nearest SHOT descriptor;
    when ``keep < 1`` only the ``keep`` fraction with the lowest first/second-neighbour
    distance ratio is used; ``C`` is the least-squares fit ``Phi1[s1, :k] C ~ Phi2[T, :k]``
    on those samples (the convention of :mod:`nrp_core.fmaps.conversions`). ``descriptors``:
    optional precomputed :func:`sample_descriptors` of the same samples (radii reused).
    """
    out = []
    by_radius: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for radius, k, keep in seeds:
        if radius not in by_radius:
            if descriptors is not None and float(radius) in descriptors:
                D1, D2 = descriptors[float(radius)]
            else:
                D1 = shot_on_samples(source, samples1, radius)
                D2 = shot_on_samples(target, samples2, radius)
            ok1 = np.linalg.norm(D1, axis=1) > 0
            T, ratio = two_nearest_ratio(D1, D2)
            ratio[~ok1] = np.inf
            by_radius[radius] = (T, ratio, ok1)
        T, ratio, ok1 = by_radius[radius]
        k = int(min(k, evecs1.shape[1], evecs2.shape[1]))
        use = ok1.copy()
        if keep < 1.0:
            use &= ratio <= np.quantile(ratio[ok1], keep) if ok1.any() else False
        if use.sum() < 2 * k:
            continue
        P1 = evecs1[samples1[use], :k]
        P2 = evecs2[samples2[T[use]], :k]
        C = np.linalg.lstsq(P1, P2, rcond=None)[0]
        out.append(((float(radius), k, float(keep)), C))
    return out
