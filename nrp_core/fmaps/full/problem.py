"""What every stage of full matching shares: :class:`FullProblem` and :func:`set_up`.

The set-up computes the unit-area eigenbases of both shapes (``k_final`` pairs each), their
WKS descriptors projected on the first ``k_init`` basis functions, the orientation operators
of ``n_orient`` smooth descriptor functions (and their multiplication operators, for the
descriptor-commutativity term), the farthest-point samples and, when needed, the SHOT
descriptors of the samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nrp_core.fmaps.energies import multiplication_operator, normalised_pairs, orientation_operator
from nrp_core.fmaps.params import FullParams
from nrp_core.fmaps.shot_seeds import DEFAULT_SEEDS, sample_descriptors
from nrp_core.fmaps.spectral_shape import SpectralShape, descriptors, spectral
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.mesh.shape import Shape
from nrp_core.progress import stage, tick


@dataclass
class FullProblem:
    """The data of one full-to-full match, shared by the stages.

    ``sp1``, ``sp2``: unit-area spectral data (``k_final`` eigenpairs); ``ki``: initial basis
    size; ``A (ki, n_e)``, ``B (ki, n_e)``: projected, column-normalised WKS descriptors;
    ``orient``, ``dcomm``: normalised operator pairs of the orientation and
    descriptor-commutativity terms (lists of ``((ki, ki), (ki, ki))``); ``s1``, ``s2``: the
    refinement samples (int64 vertex ids; the final refinement may replace them by denser
    ones, :func:`nrp_core.fmaps.full.refinement.use_final_samples`); ``shot_desc``:
    ``{radius: (source SHOT (len(s1), 352), target SHOT (len(s2), 352))}`` of the samples,
    empty when no SHOT seed or score is asked for; ``large``: a mesh has more than
    ``n_coverage`` vertices; ``geodesic_candidate``: when the geodesic seeds join (``'never'``
    on large meshes).
    """

    source: Shape
    target: Shape
    params: FullParams
    sp1: SpectralShape
    sp2: SpectralShape
    ki: int
    A: np.ndarray
    B: np.ndarray
    orient: list
    dcomm: list
    s1: np.ndarray
    s2: np.ndarray
    shot_desc: dict = field(default_factory=dict)
    large: bool = False
    geodesic_candidate: str = "ambiguous"

    @property
    def P1(self) -> np.ndarray:
        """``(n1, ki)`` source basis functions of the initial maps."""
        return self.sp1.evecs[:, : self.ki]

    @property
    def P2(self) -> np.ndarray:
        """``(n2, ki)`` target basis functions of the initial maps."""
        return self.sp2.evecs[:, : self.ki]


def set_up(source: Shape, target: Shape, p: FullParams, *, cache=None, progress=None) -> FullProblem:
    """Eigenbases, descriptors, operators, samples and sample SHOT of the pair (module docstring).

    ``cache``: the eigenbases' disk cache (:func:`nrp_core.fmaps.spectral_shape.spectral`).
    """
    stage(progress, 0.0, 0.15, "eigenbases")
    sp1, sp2 = spectral(source, p.k_final, cache=cache), spectral(target, p.k_final, cache=cache)
    stage(progress, 0.15, 0.22, "descriptors")
    D1, D2 = descriptors(sp1, sp2)
    tick(detail="WKS")
    ki = min(p.k_init, sp1.evals.shape[0], sp2.evals.shape[0])
    P1, P2 = sp1.evecs[:, :ki], sp2.evecs[:, :ki]
    A = P1.T @ (sp1.mass[:, None] * D1)
    B = P2.T @ (sp2.mass[:, None] * D2)
    nrm = np.linalg.norm(A, axis=0) + np.linalg.norm(B, axis=0)
    A, B = A / nrm, B / nrm
    sel = np.linspace(0, D1.shape[1] - 1, p.n_orient).astype(int)
    f1 = P1 @ A[:, sel]  # smooth (band-limited) descriptor functions
    f2 = P2 @ B[:, sel]
    O1 = orientation_operator(sp1.vertices, source.faces, P1, sp1.mass, f1)
    O2 = orientation_operator(sp2.vertices, target.faces, P2, sp2.mass, f2)
    orient = normalised_pairs(O1, O2)  # scale-free: each pair at unit mean Frobenius norm
    dcomm = []
    if p.w_dcomm > 0:  # multiplication operators of the same descriptor functions, same normalisation
        dcomm = normalised_pairs(multiplication_operator(P1, sp1.mass, f1), multiplication_operator(P2, sp2.mass, f2))
        tick(detail="multiplication operators")
    stage(progress, 0.22, 0.32, "functional maps (candidates)")
    large = max(sp1.vertices.shape[0], sp2.vertices.shape[0]) > p.n_coverage
    s1 = farthest_point_samples(sp1.vertices, p.n_samples)
    s2 = farthest_point_samples(sp2.vertices, p.n_samples)
    shot_desc = {}
    if p.shot_seeds or p.w_shot:  # SHOT of the samples: seeds and the agreement score share them
        radii = sorted({float(r) for r, _, _ in (p.shot_seeds or DEFAULT_SEEDS)})
        shot_desc = sample_descriptors(source, target, s1, s2, radii)
    return FullProblem(
        source,
        target,
        p,
        sp1,
        sp2,
        ki,
        A,
        B,
        orient,
        dcomm,
        s1,
        s2,
        shot_desc,
        large,
        "never" if large else p.geodesic_candidate,
    )
