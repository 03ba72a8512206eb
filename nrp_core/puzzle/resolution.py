"""Puzzles of fine pieces, solved on proxies at one spacing and lifted to every vertex.

The pairwise partial maps' cost grows faster than the pieces' vertex counts, and a puzzle
solves two of them per pair of pieces. So when a piece has more than ``above`` vertices, every
piece is brought to one spacing ``h = sqrt(max area / proxy_vertices)`` (model units; the
largest piece then has about ``proxy_vertices`` vertices, and the pieces keep their densities
relative to each other), decimated where that removes more than ``1 - keep_ratio`` of its
vertices (:func:`nrp_core.mesh.proxy.proxy_of`). The puzzle is solved on the proxies and its
result lifted:

- labels: each full vertex takes the label of the heaviest corner of its closest proxy
  triangle among those that have one (labels are discrete; blending would invent new ones),
  and -1 where only corners of weight 0 have one; its confidence is blended over those corners;
- pair maps: as a proxied pairwise match is lifted (:func:`nrp_core.fmaps.multires.lift_map`),
  their target regions from the nearest proxy vertex;
- overlaps, the extra pieces, the reference and the order are the proxies' (area fractions
  do not depend on the tessellation).

Memory beyond the proxies' solve: a few vectors per full vertex and one AABB tree and one
KD-tree per piece at a time.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.fmaps.elastic import surface_points_near
from nrp_core.fmaps.multires import PairProxies, lift_map
from nrp_core.mesh.proxy import blend_corner_values, proxy_of
from nrp_core.mesh.shape import Shape
from nrp_core.modes import MATCH_RESOLUTIONS as RESOLUTIONS
from nrp_core.progress import tick
from nrp_core.puzzle.result import PuzzleResult


@dataclass
class PieceProxies:
    """``spacing`` (model units, 0 when nothing was decimated) and the ``pieces`` solved (a
    proxy or the input itself, per input); ``proxied``: whether any was decimated."""

    spacing: float
    pieces: list[Shape]
    proxied: bool

    def note(self, pieces: list[Shape]) -> str:
        """One line for the result's notes: what was solved at which size."""
        if not self.proxied:
            return "solved at full resolution"
        sizes = ", ".join(f"{p.n_vertices} of {q.n_vertices}" for p, q in zip(self.pieces, pieces))
        return f"solved on proxies at one spacing of {self.spacing:.4g} model units ({sizes} vertices), then lifted to every vertex"


def plan_pieces(
    pieces: list[Shape], *, resolution: str, above: int, proxy_vertices: int, keep_ratio: float = 0.8
) -> PieceProxies:
    """The pieces to solve (module doc). ``resolution``: ``"auto"`` proxies when a piece has
    more than ``above`` vertices, ``"proxy"`` whenever the spacing makes a piece smaller by
    more than ``keep_ratio``, ``"full"`` never."""
    if resolution not in RESOLUTIONS:
        raise NRPInputError(f"unknown resolution '{resolution}'. Fix: use one of {', '.join(RESOLUTIONS)}.")
    largest = max(p.n_vertices for p in pieces)
    if resolution == "full" or (resolution == "auto" and largest <= above):
        return PieceProxies(0.0, list(pieces), False)
    h2 = max(p.area for p in pieces) / proxy_vertices
    proxies = []
    for i, p in enumerate(pieces):
        tick(i / len(pieces), f"making a proxy of '{p.name}' ({p.n_vertices:,} vertices)")
        proxies.append(proxy_of(p, p.area / h2, keep_ratio))
    proxied = any(a is not b for a, b in zip(proxies, pieces))
    return PieceProxies(float(np.sqrt(h2)) if proxied else 0.0, proxies, proxied)


def _lift_labels(
    labels: np.ndarray, confidence: np.ndarray, proxy: Shape, piece: Shape, on_proxy: tuple
) -> tuple[np.ndarray, np.ndarray]:
    """``(labels (n_original,) int64, confidence (n_original,) float32)`` of ``piece`` from its
    proxy's (``labels``, ``confidence``: per proxy original vertex; module doc); ``on_proxy``:
    ``(face, bary)``, each piece vertex's closest point on the proxy."""
    lab_p = np.asarray(labels, dtype=np.int64)[proxy.internal_to_original]
    conf_p = np.asarray(confidence, dtype=np.float64)[proxy.internal_to_original]
    face, bary = on_proxy
    corners = proxy.faces[face]
    has = lab_p[corners] >= 0
    w = np.where(has, bary, 0.0)
    heaviest = np.argmax(w, axis=1)
    lab = np.where(w.sum(axis=1) > 0, lab_p[corners[np.arange(len(face)), heaviest]], -1)
    conf = blend_corner_values(conf_p[corners], bary, has)
    return (
        piece.values_to_original(lab.astype(np.float64), fill=-1).astype(np.int64),
        piece.values_to_original(conf, fill=0.0).astype(np.float32),
    )


def lift_puzzle(res: PuzzleResult, plan: PieceProxies, pieces: list[Shape]) -> PuzzleResult:
    """The proxies' puzzle ``res`` on the input ``pieces`` (module doc); ``res`` itself when
    nothing was proxied. ``meta['resolution']`` says what was done."""
    if not plan.proxied:
        res.meta["resolution"] = plan.note(pieces)
        return res
    labels, confidence, on_proxy = [], [], []
    for i, (proxy, piece) in enumerate(zip(plan.pieces, pieces)):
        tick(i / len(pieces), "lifting the labels")
        on_proxy.append(surface_points_near(piece.vertices, proxy))  # shared by its labels and its pair maps
        lab, conf = _lift_labels(res.labels[i], res.confidence[i], proxy, piece, on_proxy[i])
        labels.append(lab)
        confidence.append(conf)
    pairs = {}
    for n, ((i, j), m) in enumerate(sorted(res.pairs.items())):
        tick(n / max(len(res.pairs), 1), "lifting the pair maps")
        pair_plan = PairProxies(plan.pieces[i], plan.pieces[j], True)
        lifted = lift_map(m, pair_plan, pieces[i], pieces[j], source_on_proxy=on_proxy[i])
        lifted.meta.pop("resolution", None)
        pairs[(i, j)] = lifted
    meta = dict(res.meta)
    meta["resolution"] = plan.note(pieces)
    meta["proxy_vertices"] = [p.n_vertices for p in plan.pieces]
    return replace(res, pairs=pairs, labels=labels, confidence=confidence, meta=meta)
