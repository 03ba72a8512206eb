"""Full matching of meshes made of several pieces: the main bodies, then the small pieces.

Artists' meshes carry eyes, teeth, buttons or clothes as separate components. Their
constant functions would fill the bottom of the Laplace spectrum, so the spectral matcher
sees only the component with the largest area on each side (:func:`match_full` on the two
sub-shapes). Every other source component is then placed on the target by a similarity
transform fitted to the body map around it (the body vertices nearest to it and their
images), and assigned one-to-one to the target component it lands on (Hungarian assignment
over centroid distances, gated by distance and size); its vertices take the nearest
vertices of that component after a few rigid ICP steps. A source component with no partner
on the target (or whose landing place is far from every target component) is left out: its
vertices map to -1, and ``meta['components']`` says which and why.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from nrp_core.fmaps.full.pipeline import match_full
from nrp_core.fmaps.full.result import FullResult
from nrp_core.fmaps.full.two_way import with_second_opinion
from nrp_core.fmaps.params import FullParams
from nrp_core.mesh.components import component_areas, component_labels, main_component, subshape
from nrp_core.mesh.shape import Shape

#: a source component may land at most this far (x the body's sqrt area) from its partner's centroid
MAX_LANDING_DISTANCE = 0.05
#: partners' areas, each relative to its body's area, may differ by at most this factor
MAX_AREA_RATIO = 4.0
#: body vertices used to fit the local transform around a component, at least
MIN_FIT_VERTICES = 60


def similarity_transform(P: np.ndarray, Q: np.ndarray, with_scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares ``(s, R (3, 3), t (3,))`` with ``s R p + t ~ q`` for ``P, Q (k, 3)`` (Umeyama);
    ``s = 1`` when ``with_scale`` is False (a rigid motion)."""
    mp, mq = P.mean(0), Q.mean(0)
    X, Y = P - mp, Q - mq
    U, S, Vt = np.linalg.svd(Y.T @ X)
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    D = np.diag([1.0, 1.0, d])
    R = U @ D @ Vt
    var = float(np.sum(X**2))
    s = float(np.sum(S * np.diag(D)) / var) if var > 0 and with_scale else 1.0
    return s, R, mq - s * R @ mp


def rigid_icp(P: np.ndarray, Q: np.ndarray, n_iter: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """``P (k, 3)`` moved rigidly onto the points ``Q (l, 3)``: ``(moved (k, 3), nearest index (k,))``."""
    tree = cKDTree(Q)
    X = P.copy()
    for _ in range(n_iter):
        _, j = tree.query(X)
        _, R, t = similarity_transform(X, Q[j], with_scale=False)
        X = X @ R.T + t
    _, j = tree.query(X)
    return X, j.astype(np.int64)


def _landings(
    source: Shape, target: Shape, lab_s: np.ndarray, body_s: np.ndarray, T: np.ndarray, pieces: list[int]
) -> dict[int, np.ndarray]:
    """Each source piece's vertices placed on the target (``{label: (k, 3)}``) by the body map."""
    body_idx = np.flatnonzero(body_s)
    tree = cKDTree(source.vertices[body_idx])
    out = {}
    for c in pieces:
        V = source.vertices[lab_s == c]
        k = min(max(MIN_FIT_VERTICES, 4 * len(V)), len(body_idx))
        _, near = tree.query(V.mean(0), k=k)
        near = body_idx[np.atleast_1d(near)]
        s, R, t = similarity_transform(source.vertices[near], target.vertices[T[near]])
        out[c] = s * V @ R.T + t
    return out


def match_full_components(source: Shape, target: Shape, params: FullParams, *, progress=None, cache=None) -> FullResult:
    """:func:`match_full` on the main bodies (with :func:`with_second_opinion`; ``progress`` and
    ``cache`` go there), small components assigned after (module docstring).

    Returns a :class:`FullResult` over ALL internal source vertices: ``T (n1,)`` internal
    target ids (-1 for left-out pieces), ``residual (n1,)`` (the body's spectral residual;
    on pieces their ICP distance in unit-area units; inf when left out) and surface points.
    """
    lab_s, lab_t = component_labels(source), component_labels(target)
    ms, mt = main_component(source), main_component(target)
    body_s, body_t = lab_s == ms, lab_t == mt
    S, Tg = (
        subshape(source, body_s, f"{source.name} (main body)"),
        subshape(target, body_t, f"{target.name} (main body)"),
    )
    res = with_second_opinion(match_full, S, Tg, params, progress=progress, cache=cache)
    idx_s, idx_t = np.flatnonzero(body_s), np.flatnonzero(body_t)
    n1 = source.n_vertices
    T = np.full(n1, -1, dtype=np.int64)
    T[idx_s] = idx_t[res.T]
    residual = np.full(n1, np.inf)
    residual[idx_s] = res.residual
    scale_s, scale_t = np.sqrt(S.area), np.sqrt(Tg.area)
    area_s, area_t = component_areas(source), component_areas(target)
    pieces_s = [c for c in range(len(area_s)) if c != ms]
    pieces_t = [d for d in range(len(area_t)) if d != mt]
    info: dict[str, Any] = {
        "source": len(area_s),
        "target": len(area_t),
        "body_vertices": [int(body_s.sum()), int(body_t.sum())],
        "matched": [],
        "left_out": [],
    }
    if pieces_s:
        landed = _landings(source, target, lab_s, body_s, T, pieces_s)
        cost = np.full((len(pieces_s), max(len(pieces_t), 1)), np.inf)
        for i, c in enumerate(pieces_s):
            rel_s = area_s[c] / scale_s**2
            for j, d in enumerate(pieces_t):
                ratio = rel_s / max(area_t[d] / scale_t**2, 1e-300)
                if 1.0 / MAX_AREA_RATIO <= ratio <= MAX_AREA_RATIO:
                    dist = np.linalg.norm(landed[c].mean(0) - target.vertices[lab_t == d].mean(0)) / scale_t
                    if dist <= MAX_LANDING_DISTANCE:
                        cost[i, j] = dist
        finite = np.where(np.isfinite(cost), cost, 1e6)
        rows, cols = linear_sum_assignment(finite) if pieces_t else (np.zeros(0, int), np.zeros(0, int))
        partner = {pieces_s[i]: (pieces_t[j], float(cost[i, j])) for i, j in zip(rows, cols) if np.isfinite(cost[i, j])}
        for c in pieces_s:
            src_idx = np.flatnonzero(lab_s == c)
            if c not in partner:
                why = (
                    "no target piece of a similar size where the body map puts it"
                    if pieces_t
                    else "the target has no pieces"
                )
                info["left_out"].append({"label": c, "vertices": int(src_idx.size), "why": why})
                continue
            d, landing = partner[c]
            tgt_idx = np.flatnonzero(lab_t == d)
            moved, near = rigid_icp(landed[c], target.vertices[tgt_idx])
            T[src_idx] = tgt_idx[near]
            residual[src_idx] = np.linalg.norm(moved - target.vertices[tgt_idx[near]], axis=1) / scale_t
            info["matched"].append(
                {"source_label": c, "target_label": d, "vertices": int(src_idx.size), "landing_distance": landing}
            )
    meta = dict(res.meta)
    meta["components"] = info
    surface_face = surface_bary = None
    if res.surface_face is not None:  # body: the sub-shape's faces are the parent's body faces, in order
        parent_faces = np.flatnonzero(body_t[target.faces].all(axis=1))
        surface_face = np.zeros(n1, dtype=np.int64)
        surface_bary = np.zeros((n1, 3))
        surface_face[idx_s] = parent_faces[res.surface_face]
        surface_bary[idx_s] = res.surface_bary
        rest = np.flatnonzero(~body_s & (T >= 0))  # pieces: the matched vertex itself, as a face corner
        if rest.size:
            vf = np.full(target.n_vertices, -1, dtype=np.int64)
            corner = np.full(target.n_vertices, 0, dtype=np.int64)
            for k in range(3):
                vf[target.faces[:, k]] = np.arange(target.n_faces)
                corner[target.faces[:, k]] = k
            surface_face[rest] = vf[T[rest]]
            surface_bary[rest, corner[T[rest]]] = 1.0
        none = np.flatnonzero(T < 0)
        surface_face[none] = 0  # left out: match_shapes writes -1 corners for these (T < 0)
    return FullResult(T, res.C, residual, meta, res.candidates, surface_face, surface_bary)
