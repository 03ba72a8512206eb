"""Stage 2 of full matching: pre-screen and score the candidates on the samples.

Every candidate is refined by ZoomOut to ``k_pre`` on the first ``n_screen`` samples; those
whose WKS residual ``||C B - A||`` exceeds ``prune_ratio`` x the best one's are dropped (a
map and its mirror have equal residuals, so no flip is lost). The rest go on to
``k_coarse`` and are scored (:meth:`Screening.evaluate`): global and local chirality,
reversed area fraction and target coverage
(:func:`nrp_core.fmaps.symmetry_scores.map_score`), spectral and descriptor residuals and
SHOT agreement. Screening converts maps in single precision: it only scores them.
"""

from __future__ import annotations

import numpy as np

from nrp_core.fmaps.chirality import chirality_score, vertex_normals
from nrp_core.fmaps.conversions import fm_to_p2p
from nrp_core.fmaps.full.problem import FullProblem
from nrp_core.fmaps.shot_seeds import shot_agreement
from nrp_core.fmaps.spectral_shape import SpectralShape
from nrp_core.fmaps.symmetry_scores import (
    coverage,
    face_normals_areas,
    local_chirality,
    map_score,
    outward_faces,
    smooth_image,
)
from nrp_core.fmaps.zoomout import zoomout
from nrp_core.parallel import parallel_map

F32 = np.float32


def coverage_points(sp1: SpectralShape, sp2: SpectralShape, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where a candidate's target coverage is measured: ``(source idx, target idx, target mass)``.

    Meshes of at most ``n`` vertices use every vertex (exact). Larger ones use ``n``
    vertices drawn at random (fixed generator seed 0) on each side, each target sample
    weighted by the lumped mass of the target vertices nearest to it, so the all-to-all
    search stays ``n x n``.
    """
    n1, n2 = sp1.vertices.shape[0], sp2.vertices.shape[0]
    if max(n1, n2) <= n:
        return np.arange(n1), np.arange(n2), sp2.mass
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    i1 = np.sort(rng.choice(n1, min(n, n1), replace=False))
    i2 = np.sort(rng.choice(n2, min(n, n2), replace=False))
    owner = cKDTree(sp2.vertices[i2]).query(sp2.vertices)[1]
    return i1, i2, np.bincount(owner, weights=sp2.mass, minlength=len(i2))


class Screening:
    """The screening data of a problem and the ZoomOut/score steps that use it.

    ``c1``, ``c2``: the screening samples (prefixes of the problem's samples); ``n2 (n2, 3)``:
    target outward vertex normals; ``f1o``, ``fa1``: outward source faces and their areas;
    ``k_mid``: the scoring basis size, ``k_pre``: the pre-screen's; ``shot_screen``: the SHOT
    descriptors of the screening samples.
    """

    def __init__(self, pr: FullProblem) -> None:
        p = pr.params
        self.pr = pr
        self.c1, self.c2 = pr.s1[: p.n_screen], pr.s2[: p.n_screen]  # FPS prefixes are FPS samples too
        self.n2 = vertex_normals(pr.sp2.vertices, pr.target.faces)
        self.f1o = outward_faces(pr.sp1.vertices, pr.source.faces)
        self.fa1 = face_normals_areas(pr.sp1.vertices, self.f1o)[1]
        self.k_mid = min(p.k_coarse, p.k_final)
        self.cov1, self.cov2, self.cov_mass = coverage_points(pr.sp1, pr.sp2, p.n_coverage)
        self.shot_screen = {r: (D1_[: len(self.c1)], D2_[: len(self.c2)]) for r, (D1_, D2_) in pr.shot_desc.items()}
        self.k_pre = min(p.k_pre, self.k_mid)

    def descr_residual(self, C: np.ndarray, k_max: int) -> float:
        """``||C B - A||`` on the leading ``min(ki, k_max, len(C))`` functions."""
        k_d = min(self.pr.ki, k_max, C.shape[0])
        return float(np.linalg.norm(C[:k_d, :k_d] @ self.pr.B[:k_d] - self.pr.A[:k_d]))

    def zoomout_to(self, C: np.ndarray, k: int) -> np.ndarray:
        """ZoomOut of ``C`` to ``k x k`` on the screening samples (single precision)."""
        sp1, sp2 = self.pr.sp1, self.pr.sp2
        return zoomout(
            C,
            sp1.evecs,
            sp2.evecs,
            sp1.mass,
            k_final=k,
            step=self.pr.params.zoomout_step,
            samples1=self.c1,
            samples2=self.c2,
            return_p2p=False,
            dtype=F32,
        )

    def prescreen(self, candidate: tuple) -> tuple:
        """``(label, tag, C (k_pre, k_pre), descriptor residual)`` of one candidate ``(label, tag, C0)``."""
        wo, sg, C0 = candidate
        Cp = self.zoomout_to(C0, self.k_pre)
        return wo, sg, Cp, self.descr_residual(Cp, self.k_pre)

    def evaluate(self, wo, sg, Cp: np.ndarray, res_pre: float) -> dict:
        """ZoomOut to ``k_mid`` and every score of one pre-screened candidate (a dict)."""
        pr, sp1, sp2 = self.pr, self.pr.sp1, self.pr.sp2
        c1, c2, n2 = self.c1, self.c2, self.n2
        Cm = self.zoomout_to(Cp, self.k_mid)
        Tm, dm = fm_to_p2p(Cm, sp1.evecs[c1], sp2.evecs[c2], return_dist=True, dtype=F32)
        # full source against the (current) target samples: cheap, and dense enough for the smooth tests
        Tfull = pr.s2[fm_to_p2p(Cm, sp1.evecs, sp2.evecs[pr.s2], dtype=F32)]
        chir = chirality_score(Tfull, sp1, sp2, pr.source.faces, n2)
        img = smooth_image(Tfull, sp1.evecs, sp2.evecs, sp1.mass, sp2.mass, sp2.vertices, k=30)
        lchir, lrev, _ = local_chirality(Tfull, self.f1o, img, n2, self.fa1)
        cov = coverage(fm_to_p2p(Cm, sp1.evecs[self.cov1], sp2.evecs[self.cov2], dtype=F32), self.cov_mass)
        descr_res = self.descr_residual(Cm, Cm.shape[0])
        return {
            "w_orient": wo,
            "sign": sg,
            "C": Cm,
            "chirality": chir,
            "residual": float(np.mean(dm)),
            "descr_residual": descr_res,
            "descr_residual_pre": res_pre,
            "local_chirality": lchir,
            "reversed": lrev,
            "coverage": cov,
            "score": map_score(lchir, lrev, cov),
            "T_screen": Tm,
            "shot_agreement": shot_agreement(Tm, self.shot_screen) if self.shot_screen else 0.0,
        }

    def screen(self, initial: list[tuple]) -> list[dict]:
        """Pre-screen every candidate, drop those far above the best residual, score the rest (dicts)."""
        pre = parallel_map(self.prescreen, initial)  # candidates are independent: one thread each (nrp_core.parallel)
        best_pre = min(x[3] for x in pre)
        ratio = self.pr.params.prune_ratio
        return parallel_map(lambda x: self.evaluate(*x), [x for x in pre if not (ratio and x[3] > ratio * best_pre)])
