"""Full-shape functional-map matching: spectral set-up, flip-safe initialisation, ZoomOut.

Pipeline (:func:`match_full`):
1. unit-area eigenbases of both shapes (``evals * area``, ``evecs * sqrt(area)``), so every
   weight below is scale-free;
2. WKS descriptors on a common energy range, projected on ``k_init`` basis functions;
3. two exact quadratic solves (:func:`nrp_core.fmaps.energies.solve_fm`), one with the
   orientation-PRESERVING term and one with the orientation-REVERSING term, i.e. the map and
   its symmetric flip;
   Candidates: the orientation-preserving and -reversing solves (for each ``w_orient``) and
   ZoomOut seeds ``diag(+-1)`` on the first ``n_sign_seeds`` eigenfunctions (all signs);
   and SHOT nearest-neighbour maps on a few basis functions (:mod:`nrp_core.fmaps.shot_seeds`:
   extrinsic and not mirror-symmetric, they reach pose pairs no spectral seed reaches);
4. each candidate is refined by ZoomOut to ``k_pre`` on the samples; those whose WKS residual
   exceeds ``prune_ratio`` x the best one's are dropped (mirror pairs have equal residuals);
   the rest go on to ``k_coarse`` and are scored by
   :func:`nrp_core.fmaps.symmetry_scores.map_score` (per-face orientation agreement, the
   reversed area fraction and the target coverage: left/right flips, also partial ones,
   reverse orientation where they flip and map two sides onto one); the best score wins
   (the descriptor residual cannot tell a map from its mirror: WKS is symmetric), less
   ``w_residual`` x the relative excess of its spectral nearest-neighbour residual over the
   best candidate's (which separates right maps from consistently limb-swapped ones);
   candidates that reverse orientation (local chirality below ``reorient_below``) are
   re-solved from their extremity landmarks under orientation preservation
   (:mod:`nrp_core.fmaps.reorient`) and scored the same way: on human bodies they are often a
   front/back reflection whose left/right mirror (a half-turn about the body axis, wrong
   everywhere) would otherwise win;
5. up to ``n_finalists`` candidates within ``finalist_margin`` of the best selection (with
   different maps) are refined to ``k_final``, and the one with the highest full-bandwidth
   local chirality + ``w_final_shot`` x SHOT agreement (:func:`nrp_core.fmaps.shot_seeds.shot_agreement`)
   - ``w_final_distortion`` x elastic distortion wins: a half-turn keeps orientation but
   sends the face to the back of the head; when there is more than one finalist, up to two
   pose-independent seeds (:mod:`nrp_core.fmaps.geodesic_seed`: SHOT matches kept by
   geodesic consistency) join them first, since the coarse scores could not decide
   (measured on all 300 FAUST_r test pairs: the three pairs whose every spectral candidate
   ended on a half-turn or a partial flip are right with them);
6. the winner is refined to ``k_final`` by two-way ZoomOut (``refine='bijective'``, default: both
   directions, each the other's inverse, which avoids the many-to-one patches that misplace a
   transferred edit) or one-way ZoomOut (``refine='zoomout'``) (the finalists already are);
   final full-resolution conversion;
7. elastic refinement (:mod:`nrp_core.fmaps.elastic`): the source is bent as rigidly as
   possible onto the target, anchored at its images, and each source vertex takes the target
   vertex nearest its deformed position (about a tenth lower error on FAUST_r).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from nrp_core.fmaps.conversions import fm_to_p2p, p2p_to_fm
from nrp_core.fmaps.energies import multiplication_operator, normalised_pairs, orientation_operator, solve_fm
from nrp_core.fmaps.symmetry_scores import (coverage, face_normals_areas, local_chirality, map_score, outward_faces,
                                            smooth_image)
from nrp_core.errors import NRPInputError
from nrp_core.fmaps.elastic import elastic_refine, surface_points_near
from nrp_core.fmaps.geodesic_seed import geodesic_seed_maps
from nrp_core.fmaps.reorient import base_equations, reoriented_map
from nrp_core.fmaps.shot_seeds import DEFAULT_SEEDS, sample_descriptors, shot_agreement, shot_seed_maps
from nrp_core.parallel import parallel_map
from nrp_core.progress import reports_progress, stage, tick
from nrp_core.fmaps.zoomout import farthest_point_samples, zoomout, zoomout_bijective
from nrp_core.mesh.shape import Shape, area_weighted_vertex_normals


@dataclass
class SpectralShape:
    """Unit-area spectral data of a shape: ``evals (k,)``, ``evecs (n, k)`` M-orthonormal for
    ``mass (n,)`` (unit total area), ``vertices (n, 3)`` scaled to unit area."""

    shape: Shape
    evals: np.ndarray
    evecs: np.ndarray
    mass: np.ndarray
    vertices: np.ndarray


def spectral(shape: Shape, k: int) -> SpectralShape:
    """Unit-area spectral data with ``k`` eigenpairs (memoised by :func:`nrp_core.spectral.eigenbasis`)."""
    from nrp_core.spectral import eigenbasis

    eb = eigenbasis(shape, k)
    a = shape.area
    s = np.sqrt(a)
    return SpectralShape(shape, np.asarray(eb.evals) * a, np.asarray(eb.evecs) * s, np.asarray(eb.mass) / a,
                         (shape.vertices - shape.vertices.mean(0)) / s)


def descriptors(sp1: SpectralShape, sp2: SpectralShape, n_energies: int = 100, k_descr: int | None = None):
    """WKS (:mod:`nrp_core.descriptors.wks`, pyFM's 7-sigma rule) of both shapes on one shared
    log-energy range: ``(D1 (n1, n_energies), D2 (n2, n_energies)) float64``.

    The range runs from the smallest non-zero unit-area eigenvalue of either shape to the
    smaller of the two largest, so both shapes see the same band-pass filters.
    """
    from nrp_core.descriptors.wks import wks_from_spectrum

    kd = k_descr or min(sp1.evals.shape[0], sp2.evals.shape[0])
    ev = np.concatenate([sp1.evals[:kd], sp2.evals[:kd]])
    floor = 1e-5 * float(ev.max())
    ev = ev[ev > floor]
    e_min, e_max = float(np.log(ev.min())), float(np.log(min(sp1.evals[kd - 1], sp2.evals[kd - 1])))
    sigma = 7.0 * (e_max - e_min) / n_energies
    energies = np.linspace(e_min + 2 * sigma, e_max - 2 * sigma, n_energies)
    D1 = wks_from_spectrum(sp1.evals[:kd], sp1.evecs[:, :kd], energies, sigma, floor=floor)
    tick(detail="WKS")
    D2 = wks_from_spectrum(sp2.evals[:kd], sp2.evecs[:, :kd], energies, sigma, floor=floor)
    return D1, D2


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(n, 3)`` area-weighted vertex normals, oriented outward w.r.t. the centroid on average."""
    v0, v1, v2 = (vertices[faces[:, i]] for i in range(3))
    fn = np.cross(v1 - v0, v2 - v0)
    inward = np.sum(np.einsum("ij,ij->i", (v0 + v1 + v2) / 3 - vertices.mean(0), fn)) < 0
    vn = area_weighted_vertex_normals(vertices, faces)
    return -vn if inward else vn


def chirality_score(T: np.ndarray, sp1: "SpectralShape", sp2: "SpectralShape", faces1: np.ndarray,
                    normals2: np.ndarray, k: int = 20, k2: int | None = None) -> float:
    """Orientation agreement in [-1, 1] of the pointwise map ``T (n1,)``: +1 keeps, -1 mirrors.

    The target coordinates are pulled back through the band-limited map (``k`` basis
    functions), which gives a smooth image of the source; each source triangle's normal in
    that image is compared with the target's outward normals at the matched vertices.
    Left/right flips are orientation-reversing, so they score near -1. Area weighted.
    """
    from nrp_core.fmaps.conversions import p2p_to_fm

    k2 = min(k if k2 is None else k2, sp2.evecs.shape[1])
    k = min(k, sp1.evecs.shape[1])
    C = p2p_to_fm(T, sp1.evecs[:, :k], sp2.evecs[:, :k2], sp1.mass)
    coords = sp2.evecs[:, :k2].T @ (sp2.mass[:, None] * sp2.vertices)  # (k2, 3)
    F = sp1.evecs[:, :k] @ (C @ coords)  # (n1, 3) smooth image
    f = faces1
    cr = np.cross(F[f[:, 1]] - F[f[:, 0]], F[f[:, 2]] - F[f[:, 0]])
    nn = normals2[T[f]].sum(axis=1)
    # source faces are oriented outward (vertex_normals convention) when sp1 is
    v1n = vertex_normals(sp1.vertices, f)
    s1 = np.sign(np.sum(np.einsum("ij,ij->i", np.cross(sp1.vertices[f[:, 1]] - sp1.vertices[f[:, 0]],
                                                      sp1.vertices[f[:, 2]] - sp1.vertices[f[:, 0]]), v1n[f].sum(1))))
    den = np.sum(np.linalg.norm(cr, axis=1) * np.linalg.norm(nn, axis=1))
    return float(s1 * np.sum(np.einsum("ij,ij->i", cr, nn)) / max(den, 1e-300))


def _final_chirality(C, sp1: "SpectralShape", sp2: "SpectralShape", s2: np.ndarray, f1o: np.ndarray,
                     n2: np.ndarray, fa1: np.ndarray) -> float:
    """Local chirality of the full-bandwidth map ``C`` (the finalists' round measure)."""
    Tf = s2[fm_to_p2p(C, sp1.evecs, sp2.evecs[s2], dtype=np.float32)]
    img = smooth_image(Tf, sp1.evecs, sp2.evecs, sp1.mass, sp2.mass, sp2.vertices, k=60)
    return float(local_chirality(Tf, f1o, img, n2, fa1)[0])


def _quality(best: dict, finalists: list, cands: list, overlap: float, use_elastic: bool, chirality) -> dict:
    """:func:`nrp_core.fmaps.quality.map_quality` of the chosen candidate ``best``: its final
    chirality (``chirality()`` computes it when the finalists' round did not), its margin over
    the other finalists, or else over the best coarse candidate with a different map, and its
    elastic distortion."""
    from nrp_core.fmaps.quality import map_quality

    chir = best["final_chirality"] if "final_chirality" in best else chirality()
    others = [f for f in finalists if f is not best and "final_score" in f]
    if others:
        margin = best["final_score"] - max(f["final_score"] for f in others)
    else:
        rivals = [c["selection"] for c in cands if c is not best and c.get("selection") is not None
                  and np.mean(c["T_screen"] == best["T_screen"]) < overlap]
        margin = best["selection"] - max(rivals) if rivals and best.get("selection") is not None else None
    distortion = best["elastic"].distortion if use_elastic and "elastic" in best else None
    return map_quality(chir, margin, distortion)


@dataclass
class FullResult:
    """``T (n1,) int64`` internal target vertex per internal source vertex; ``C (k, k)``;
    ``residual (n1,)`` spectral-embedding distance; ``meta`` dict; with the elastic step
    ``surface_face (n1,) int64`` / ``surface_bary (n1, 3)``: each source vertex's image as a
    point on the target surface (internal target face and barycentric weights), else None."""

    T: np.ndarray
    C: np.ndarray
    residual: np.ndarray
    meta: dict = field(default_factory=dict)
    candidates: list = field(default_factory=list)  # (label, C after coarse ZoomOut), for diagnostics
    surface_face: np.ndarray | None = None
    surface_bary: np.ndarray | None = None


def coverage_points(sp1: "SpectralShape", sp2: "SpectralShape", n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where a candidate's target coverage is measured: ``(source idx, target idx, target mass)``.

    Meshes of at most ``n`` vertices use every vertex (exact). Larger ones use ``n``
    vertices drawn at random (fixed seed) on each side, each target sample weighted by the
    lumped mass of the target vertices nearest to it, so the all-to-all search stays
    ``n x n`` (a 50k pair would otherwise search 2.5e9 pairs per candidate). Random rather
    than farthest-point samples: 10k farthest points on 50k vertices took 12 s a side.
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


@reports_progress
def match_full(source: Shape, target: Shape, *, k_init: int = 30, k_final: int = 120, n_samples: int = 1000,
               w_descr: float = 1.0, w_lap: float = 1e-2, w_orient: float | tuple = (0.1, 1.0), n_orient: int = 10, k_coarse: int = 50,
               zoomout_step: int = 1, progress=None, try_flip: bool = True,
               use_rigid_candidate: bool = False, n_sign_seeds: int = 3,
               n_screen: int = 1000, final_step: int = 2, w_dcomm: float = 0.1, refine: str = "bijective",
               shot_seeds: tuple | None = DEFAULT_SEEDS, k_pre: int = 20, prune_ratio: float | None = 5.0, w_residual: float = 2.0,
               n_final_samples: int | None = None, n_coverage: int = 10000, reorient_below: float | None = -0.3,
               n_landmarks: int | tuple = (6, 8), landmark_tol: float = 0.05, w_shot: float = 0.0, n_finalists: int = 3, finalist_margin: float = 0.45,
               finalist_overlap: float = 0.5,
               w_final_shot: float = 3.0, elastic: bool = True,
               w_final_distortion: float = 5.0, geodesic_candidate: str = "ambiguous") -> FullResult:
    """Full-to-full functional map, flip-disambiguated; see the module docstring.

    ``n_samples``: farthest-point samples per shape for screening and refinement;
    ``n_final_samples``: optionally more samples for the final refinement only (2500 on
    FAUST_r 5k: mean error 1.77/1.21/1.53/1.59 -> 1.61/1.17/1.37/1.53 on four pairs, at
    twice the time, so not the default); ``n_coverage``: meshes above this many vertices
    measure each candidate's coverage on that many samples (:func:`coverage_points`) and
    convert the final map in single precision. ``reorient_below``, ``n_landmarks``,
    ``landmark_tol``: which candidates are re-oriented (local chirality below; ``None`` turns it
    off), from how many extremity landmarks (one count or several: each count gives its own
    re-solved candidate; 6 and 8 together fix more FAUST_r pairs than either alone, since the
    6th-8th farthest-point samples are sometimes torso points that the reflection moves), and
    the unit-area distance under which two landmark sets count as one; ``n_finalists``, ``finalist_margin``, ``finalist_overlap``,
    ``w_final_shot``: the finalist round (how many, how close in selection score, the largest
    shared fraction of sample matches between two finalists, the SHOT weight). ``elastic``:
    refine the final vertex map by bending the source onto the target
    (:func:`nrp_core.fmaps.elastic.elastic_refine`; surfaces only). ``C`` and the residual
    stay those of the spectral map. ``w_final_distortion``: with ``elastic``, each finalist is
    bent onto the target and its ARAP distortion, times this weight, is subtracted from its
    final score (partial flips and twists stretch the source; a half-turn does not, which
    SHOT agreement sees instead). ``geodesic_candidate``: when the (up to two) pose-independent
    seeds of :mod:`nrp_core.fmaps.geodesic_seed` join: ``'ambiguous'`` (default) as extra
    finalists whenever the coarse stage leaves more than one finalist (about 3-6 s more on a
    5k FAUST_r pair, one thread), ``'always'`` into the candidate pool, ``'never'``; meshes
    above ``n_coverage`` vertices never get them (their geodesic distances cost too much there).
    """
    if geodesic_candidate not in ("ambiguous", "always", "never"):
        raise NRPInputError(f"geodesic_candidate={geodesic_candidate!r}. Fix: use 'ambiguous', 'always' or 'never'.")
    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    stage(progress, 0.0, 0.15, "eigenbases")
    sp1, sp2 = spectral(source, k_final), spectral(target, k_final)
    timings["eigen"] = time.perf_counter() - t0
    stage(progress, 0.15, 0.22, "descriptors")
    t = time.perf_counter()
    D1, D2 = descriptors(sp1, sp2)
    tick(detail="WKS")
    ki = min(k_init, sp1.evals.shape[0], sp2.evals.shape[0])
    P1, P2 = sp1.evecs[:, :ki], sp2.evecs[:, :ki]
    A = P1.T @ (sp1.mass[:, None] * D1)
    B = P2.T @ (sp2.mass[:, None] * D2)
    nrm = np.linalg.norm(A, axis=0) + np.linalg.norm(B, axis=0)
    A, B = A / nrm, B / nrm
    sel = np.linspace(0, D1.shape[1] - 1, n_orient).astype(int)
    f1 = P1 @ A[:, sel]  # smooth (band-limited) descriptor functions
    f2 = P2 @ B[:, sel]
    O1 = orientation_operator(sp1.vertices, source.faces, P1, sp1.mass, f1)
    O2 = orientation_operator(sp2.vertices, target.faces, P2, sp2.mass, f2)
    orient = normalised_pairs(O1, O2)  # scale-free: each pair at unit mean Frobenius norm
    dcomm = []
    if w_dcomm > 0:  # multiplication operators of the same descriptor functions, same normalisation
        dcomm = normalised_pairs(multiplication_operator(P1, sp1.mass, f1), multiplication_operator(P2, sp2.mass, f2))
        tick(detail="multiplication operators")
    timings["descriptors"] = time.perf_counter() - t
    stage(progress, 0.22, 0.32, "functional maps (candidates)")
    t = time.perf_counter()
    signs = [1.0, -1.0] if try_flip else [1.0]
    worients = tuple(w_orient) if isinstance(w_orient, (tuple, list)) else (w_orient,)
    C0s = [(wo, sg, solve_fm(A, B, sp1.evals[:ki], sp2.evals[:ki], w_descr=w_descr, w_lap=w_lap, orient=orient,
                            w_orient=wo, orient_sign=sg, dcomm=dcomm, w_dcomm=w_dcomm)) for wo in worients for sg in signs]
    if use_rigid_candidate:  # an extrinsic candidate: rigid ICP after alignment, as a pull-back
        from nrp_core.baselines import rigid_icp_map

        T_r = rigid_icp_map(source, target, n_iter=15, n_points=1500)
        C0s.append(("rigid", 0.0, p2p_to_fm(T_r, P1, P2, sp1.mass)))
    if n_sign_seeds:  # ZoomOut seeds diag(+-1) on the first eigenfunctions (ZoomOut README's recipe), all signs
        import itertools

        c00 = float(np.sign(sp1.evecs[:, 0].sum()) * np.sign(sp2.evecs[:, 0].sum()))
        for sg_ in itertools.product([1.0, -1.0], repeat=n_sign_seeds):
            C0s.append(("signs", sg_, np.diag([c00, *sg_])))
    large = max(sp1.vertices.shape[0], sp2.vertices.shape[0]) > n_coverage
    if large:
        geodesic_candidate = "never"

    def geodesic_seeds():
        """The pose-independent seeds as ``k_init`` functional maps (a list, maybe empty)."""
        return [p2p_to_fm(T_g, P1, P2, sp1.mass) for T_g in geodesic_seed_maps(source, target)]

    if geodesic_candidate == "always":
        C0s.extend(("geodesic", float(i), C_g) for i, C_g in enumerate(geodesic_seeds()))
    s1 = farthest_point_samples(sp1.vertices, n_samples)
    s2 = farthest_point_samples(sp2.vertices, n_samples)
    shot_desc = {}
    if shot_seeds or w_shot:  # SHOT of the samples: seeds and the agreement score share them
        radii = sorted({float(r) for r, _, _ in (shot_seeds or DEFAULT_SEEDS)})
        shot_desc = sample_descriptors(source, target, s1, s2, radii)
    if shot_seeds:  # extrinsic, chirality-aware seeds from SHOT matches on the samples
        for seed, C in shot_seed_maps(source, target, sp1.evecs, sp2.evecs, s1, s2, shot_seeds, descriptors=shot_desc):
            C0s.append(("shot", seed, C))
    timings["fm_solve"] = time.perf_counter() - t
    stage(progress, 0.32, 0.52, "ZoomOut: scoring candidates")
    t = time.perf_counter()
    c1, c2 = s1[:n_screen], s2[:n_screen]  # FPS prefixes are FPS samples too
    n2 = vertex_normals(sp2.vertices, target.faces)
    f1o = outward_faces(sp1.vertices, source.faces)
    fa1 = face_normals_areas(sp1.vertices, f1o)[1]
    k_mid = min(k_coarse, k_final)
    cov1, cov2, cov_mass = coverage_points(sp1, sp2, n_coverage)
    shot_screen = {r: (D1_[:len(c1)], D2_[:len(c2)]) for r, (D1_, D2_) in shot_desc.items()}
    f32 = np.float32  # screening only scores maps: single-precision nearest neighbours suffice
    # pre-screen: every candidate to k_pre; those whose descriptor residual is far above the
    # best one's cannot be right (a map and its mirror have equal residuals, so no flip is lost)
    k_pre = min(k_pre, k_mid)
    def descr_residual(C, k_max):
        """``||C B - A||`` on the leading ``min(ki, k_max, len(C))`` functions."""
        k_d = min(ki, k_max, C.shape[0])
        return float(np.linalg.norm(C[:k_d, :k_d] @ B[:k_d] - A[:k_d]))

    def prescreen(candidate):
        wo, sg, C0 = candidate
        Cp = zoomout(C0, sp1.evecs, sp2.evecs, sp1.mass, k_final=k_pre, step=zoomout_step, samples1=c1, samples2=c2,
                     return_p2p=False, dtype=f32)
        return wo, sg, Cp, descr_residual(Cp, k_pre)

    pre = parallel_map(prescreen, C0s)  # candidates are independent: one thread each (nrp_core.parallel)
    best_pre = min(p[3] for p in pre)
    timings["screen_pre"] = time.perf_counter() - t

    def evaluate(wo, sg, Cp, res_pre):
        """ZoomOut to ``k_mid`` and every score of one candidate (a dict)."""
        Cm = zoomout(Cp, sp1.evecs, sp2.evecs, sp1.mass, k_final=k_mid, step=zoomout_step, samples1=c1, samples2=c2,
                     return_p2p=False, dtype=f32)
        Tm, dm = fm_to_p2p(Cm, sp1.evecs[c1], sp2.evecs[c2], return_dist=True, dtype=f32)
        # full source against the target samples: cheap, and dense enough for the smooth tests
        Tfull = s2[fm_to_p2p(Cm, sp1.evecs, sp2.evecs[s2], dtype=f32)]
        chir = chirality_score(Tfull, sp1, sp2, source.faces, n2)
        img = smooth_image(Tfull, sp1.evecs, sp2.evecs, sp1.mass, sp2.mass, sp2.vertices, k=30)
        lchir, lrev, _ = local_chirality(Tfull, f1o, img, n2, fa1)
        cov = coverage(fm_to_p2p(Cm, sp1.evecs[cov1], sp2.evecs[cov2], dtype=f32), cov_mass)
        descr_res = descr_residual(Cm, Cm.shape[0])
        return {"w_orient": wo, "sign": sg, "C": Cm, "chirality": chir, "residual": float(np.mean(dm)),
                "descr_residual": descr_res, "descr_residual_pre": res_pre, "local_chirality": lchir, "reversed": lrev,
                "coverage": cov, "score": map_score(lchir, lrev, cov), "T_screen": Tm,
                "shot_agreement": shot_agreement(Tm, shot_screen) if shot_screen else 0.0}

    cands = parallel_map(lambda p: evaluate(*p), [p for p in pre if not (prune_ratio and p[3] > prune_ratio * best_pre)])
    timings["screen"] = time.perf_counter() - t
    landmark_counts = [n for n in np.atleast_1d(n_landmarks).astype(int) if n > 0]
    if reorient_below is not None and landmark_counts:
        # orientation-reversed candidates (often a front/back reflection that keeps the
        # extremities right): their landmark pairs, re-solved under orientation preservation
        seen: list[np.ndarray] = []
        jobs = []
        for c, n_lm in [(c, n) for c in cands if c["local_chirality"] < reorient_below for n in landmark_counts]:
            L1 = c1[:n_lm]
            L2 = c2[c["T_screen"][:n_lm]]
            P = sp2.vertices[L2]  # unit-area units
            if any(len(Q) == len(P) and np.all(np.linalg.norm(P - Q, axis=1) < landmark_tol) for Q in seen):
                continue  # (nearly) the same landmark pairs as an earlier re-solve
            seen.append(P)
            jobs.append((c, L1, L2))
        base = base_equations(A, B, sp1, sp2, orient) if jobs else None

        def reorient(job):
            c, L1, L2 = job
            C0 = reoriented_map(A, B, sp1, sp2, L1, L2, orient, base=base)
            Cp = zoomout(C0, sp1.evecs, sp2.evecs, sp1.mass, k_final=k_pre, step=zoomout_step, samples1=c1,
                         samples2=c2, return_p2p=False, dtype=f32)
            return evaluate("reoriented", (str(c["w_orient"]), str(c["sign"])), Cp, descr_residual(Cp, k_pre))

        cands.extend(parallel_map(reorient, jobs))
    timings["reorient"] = time.perf_counter() - t
    # the descriptors cannot tell a map from its (partial) mirror; orientation and coverage can.
    # Among orientation-keeping maps, a wrong one (limbs swapped consistently) fits the spectral
    # embedding worse: its residual excess over the best candidate's is penalised. ``w_shot``
    # (off by default) also penalises a SHOT-agreement shortfall here; measured, it helps less
    # than the same score in the finalist round below, where the maps are sharp.
    res_min = max(min(c["residual"] for c in cands), 1e-12)
    shot_max = max(max(c["shot_agreement"] for c in cands), 1e-12)
    for c in cands:
        c["selection"] = (c["score"] - w_residual * (c["residual"] / res_min - 1.0)
                          + w_shot * (c["shot_agreement"] / shot_max - 1.0))
    stage(progress, 0.52, 0.7, "ZoomOut refinement")
    if n_final_samples and n_final_samples > n_samples:  # a denser final refinement (FPS: the prefix is s1/s2)
        s1 = farthest_point_samples(sp1.vertices, n_final_samples)
        s2 = farthest_point_samples(sp2.vertices, n_final_samples)

    def refine_final(C_mid):
        if refine == "bijective":  # both directions, each the other's inverse (two-way ZoomOut)
            C12, C21 = zoomout_bijective(C_mid, C_mid.T.copy(), sp1.evecs, sp2.evecs, k_final=k_final,
                                         step=final_step, samples1=s1, samples2=s2)
            return 0.5 * (C12 + C21.T)
        if refine == "zoomout":
            return zoomout(C_mid, sp1.evecs, sp2.evecs, sp1.mass, k_final=k_final, step=final_step, samples1=s1,
                           samples2=s2, return_p2p=False)
        raise NRPInputError(f"unknown refine '{refine}'. Fix: use 'zoomout' or 'bijective'.")

    ranked = sorted(cands, key=lambda c: -c["selection"])
    finalists = [ranked[0]]
    for c in ranked[1:]:  # close runners-up whose maps differ from every finalist's
        if len(finalists) >= n_finalists or c["selection"] < ranked[0]["selection"] - finalist_margin:
            break
        if all(np.mean(c["T_screen"] == f["T_screen"]) < finalist_overlap for f in finalists):
            finalists.append(c)
    if geodesic_candidate == "ambiguous" and len(finalists) > 1:
        # the coarse scores could not decide: a seed from another kind of evidence joins them
        t_g = time.perf_counter()
        seeds = parallel_map(prescreen, [("geodesic", float(i), C_g) for i, C_g in enumerate(geodesic_seeds())])
        for g in parallel_map(lambda p: evaluate(*p), seeds):
            g["selection"] = None  # not ranked with the coarse candidates
            cands.append(g)
            finalists.append(g)
        timings["geodesic_seed"] = time.perf_counter() - t_g
    for f, C_final in zip(finalists, parallel_map(lambda f: refine_final(f["C"]), finalists)):
        f["C_final"] = C_final
    timings["zoomout"] = time.perf_counter() - t
    # the all-to-all final conversion dominates on large meshes (50k x 50k x k_final): single
    # precision there (near-ties below ~1e-6 relative may resolve differently); exact below
    use_elastic = elastic and not (source.is_point_cloud or target.is_point_cloud)
    t = time.perf_counter()

    def final_map(f):
        """The finalist's full-resolution map ``(T, dist)`` and, if on, its elastic refinement."""
        if "T_full" not in f:
            stage(progress, 0.7, 0.74, "full-resolution map")
            f["T_full"] = fm_to_p2p(f["C_final"], sp1.evecs, sp2.evecs, return_dist=True,
                                    dtype=np.float32 if large else np.float64)
            if use_elastic:
                stage(progress, 0.74, 0.97, "elastic refinement")
                f["elastic"] = elastic_refine(source, target, f["T_full"][0])
        return f["T_full"]

    stage(progress, 0.7, 0.97, "elastic refinement" if use_elastic else "full-resolution map")
    if len(finalists) > 1:
        # at full bandwidth the right map keeps orientation better than a wrong one that
        # scored as well on the coarse maps, and matches SHOT better than a half-turn; a
        # partly flipped or twisted map must stretch the source to lay it onto the target
        def score_finalist(f):  # fills f's final_* entries (each finalist in its own thread)
            f["final_chirality"] = _final_chirality(f["C_final"], sp1, sp2, s2, f1o, n2, fa1)
            Ts = fm_to_p2p(f["C_final"], sp1.evecs[c1], sp2.evecs[c2], dtype=f32)
            f["final_shot"] = shot_agreement(Ts, shot_screen) if shot_screen else 0.0
            f["final_score"] = f["final_chirality"] + w_final_shot * f["final_shot"]
            if use_elastic and w_final_distortion:
                final_map(f)
                f["final_distortion"] = f["elastic"].distortion
                f["final_score"] -= w_final_distortion * f["final_distortion"]

        parallel_map(score_finalist, finalists)
        best = max(finalists, key=lambda f: f["final_score"])
    else:
        best = finalists[0]
    C = best["C_final"]
    T, dist = final_map(best)
    quality = _quality(best, finalists, cands, finalist_overlap, use_elastic,
                       lambda: _final_chirality(best["C_final"], sp1, sp2, s2, f1o, n2, fa1))
    surface = (None, None)
    if use_elastic:
        stage(progress, 0.97, 1.0, "surface points")
        T = best["elastic"].T
        surface = surface_points_near(best["elastic"].deformed, target)
    timings["final"] = time.perf_counter() - t  # finalist scores, full-resolution maps, elastic
    timings["total"] = time.perf_counter() - t0
    meta = {"method": "wks-fmap+orientation+flip-score+zoomout", "k_init": ki, "k_final": int(C.shape[0]),
            "n_samples": n_samples, "refine": refine, "elastic": bool(elastic), "w_dcomm": w_dcomm, "w_descr": w_descr, "w_lap": w_lap, "w_orient": w_orient,
            "candidates": [{k: v for k, v in c.items() if k not in ("C", "T_screen", "C_final", "T_full", "elastic")} for c in cands], "n_candidates": len(C0s),
            "chirality": [c["chirality"] for c in cands], "chosen": {"w_orient": best["w_orient"], "sign": best["sign"]},
            "finalists": [{"w_orient": f["w_orient"], "sign": f["sign"], "selection": f["selection"],
                           **{k: f[k] for k in ("final_chirality", "final_shot", "final_distortion", "final_score") if k in f}} for f in finalists],
            "timings": timings, "quality": quality}
    return FullResult(T, C, dist, meta, [(c["w_orient"], c["sign"], c["C"]) for c in cands], *surface)
