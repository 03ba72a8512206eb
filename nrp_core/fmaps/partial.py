"""Partial functional maps: a part (SOURCE) into a whole (TARGET), after Rodola et al. (PFM).

Both shapes are scaled by the WHOLE's sqrt(area), so their spectra are comparable:
removing part of a surface raises its eigenvalues, and the part's first ``r`` eigenfunctions,
``r = #{lambda_part_i < lambda_whole_k}`` (:func:`~nrp_core.fmaps.slanted.estimate_rank`, about
``k * area ratio``), correspond to the whole's first ``k``: the functional map ``C (k_part,
k_whole)`` is "slanted diagonal", ``C[i, j]`` large only near ``j = i * k / r``
(:mod:`nrp_core.fmaps.slanted`).

:func:`match_partial` first finds global rigid placements of the part on the whole
(:mod:`nrp_core.fmaps.partial_rigid`: multi-start trimmed point-to-plane ICP, proper
rotations only, so never mirrored; 30 kept). When the best trimmed residual is above
``rigid_accept`` (0.02 sqrt(area)) the spectral partial functional map below also runs.
Then (:mod:`nrp_core.fmaps.part_candidates`) the placements, the spectral map and the
partial-to-partial map are scored by SHOT agreement, the 8 best are re-mapped by geodesic
distances to their trusted landmarks (:mod:`nrp_core.fmaps.part_remap`: follows a limb in
another pose) and bent onto the whole, and the one with the best refined SHOT agreement
plus elastic distortion wins, rather than the spectral map alone or the best-residual
placement. The spectral map alternates:
1. C-step candidates: WKS with the orientation term (both signs), and SHOT (PFM's
   descriptor; :mod:`nrp_core.fmaps.partial_init`), once with the slanted-diagonal penalty
   ``||C o W||^2`` (exact row-wise solve) and once with the orientation term, at
   ``shot_k_whole`` whole basis sizes. The part's WKS is distorted by the cut (its
   eigenfunctions are not the whole's restricted ones), SHOT only within one support
   radius of it. Each candidate is refined by rectangular ZoomOut to ``k_coarse``; among
   those whose mapped triangles keep their orientation (chirality > 0.5, else the most
   orientation-preserving) the one whose pointwise map best preserves SHOT on the part's
   interior wins (:func:`~nrp_core.fmaps.shot_pairs.shot_agreement`; the WKS residual
   ``||C B - A||`` when ``shot_radius=None``);
2. pointwise step: rectangular ZoomOut on farthest-point samples (``k_part`` grows with
   ``k_whole * r / k``), adjoint nearest neighbours;
3. region step: ``v`` = the image of the part on the whole, closed by diffusion and
   thresholded so that its area matches the part's (area term), which also smooths its
   boundary (boundary-length regulariser).
Part vertices whose spectral residual is far above the typical one get -1.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from nrp_core.descriptors.wks import wks_from_spectrum
from nrp_core.errors import NRPInputError
from nrp_core.fmaps.chirality import chirality_score, vertex_normals
from nrp_core.fmaps.conversions import nearest_rows
from nrp_core.fmaps.energies import normalised_pairs, orientation_operator, solve_fm
from nrp_core.fmaps.part_candidates import PartCandidate, choose_part_map, p2p_candidate, rigid_pool
from nrp_core.fmaps.part_remap import map_scale
from nrp_core.fmaps.partial_init import shot_candidate, shot_coefficients
from nrp_core.fmaps.partial_result import PartialResult
from nrp_core.fmaps.partial_rigid import rigid_candidate_maps
from nrp_core.fmaps.shot_pairs import interior_mask, shot_agreement, shot_pair
from nrp_core.fmaps.slanted import estimate_rank
from nrp_core.fmaps.spectral_shape import SpectralShape, spectral
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.mesh.shape import Shape
from nrp_core.parallel import parallel_map
from nrp_core.progress import reports_progress
from nrp_core.spectral import laplacian


def _wks_over_range(
    evals: np.ndarray, evecs: np.ndarray, n_energies: int = 100, log_range: tuple[float, float] | None = None
) -> np.ndarray:
    """WKS ``(n, n_energies) float64`` with the pyFM 7-sigma rule over a given log-energy range.

    The part and the whole use one ``log_range`` (default: [log l_min, log l_max] of the
    non-zero eigenvalues of ``evals (k,)``), so their descriptors are comparable; sigma =
    7 x spacing, the range shrunk by 2 sigma at both ends; each energy normalised by the
    sum of its filter over the kept eigenvalues (above ``1e-5 * max``).
    """
    floor = 1e-5 * max(float(np.max(evals)), 1e-12)
    log_e = np.log(evals[evals > floor])
    e_min, e_max = (float(log_e.min()), float(log_e.max())) if log_range is None else log_range
    sigma = 7.0 * (e_max - e_min) / n_energies
    energies = np.linspace(e_min + 2 * sigma, e_max - 2 * sigma, n_energies)
    return wks_from_spectrum(evals, evecs, energies, sigma, floor=floor)


def _rescaled(shape: Shape, k: int, scale_area: float) -> SpectralShape:
    """Spectral data with vertices/evals/mass expressed in units of ``sqrt(scale_area)``."""
    sp1 = spectral(shape, k)  # unit-area of its own; convert to the common scale
    ratio = shape.area / scale_area
    return SpectralShape(
        shape, sp1.evals / ratio, sp1.evecs / np.sqrt(ratio), sp1.mass * ratio, sp1.vertices * np.sqrt(ratio)
    )


def _smoother(whole: Shape, sw: SpectralShape, t: float) -> sla.SuperLU:
    S, M = laplacian(whole)
    Mn = sp.diags(sw.mass)
    return sla.splu(sp.csc_matrix(Mn + t * S)), Mn


def _rect_zoomout(C, pn, pw, kp, kw, k_whole, r, kp_max, step=2):
    """Rectangular ZoomOut on samples: ``pn (s_p, >=kp)`` part rows, ``pw (s_w, >=kw)`` whole rows."""
    while True:
        Ts, dist = nearest_rows(pn[:, :kp], pw[:, :kw] @ C.T)
        if kw >= k_whole:
            return C, kp, kw, Ts, dist
        kw = min(kw + step, k_whole)
        kp = min(max(int(round(kw * r / k_whole)), 3), kp_max)
        C = _fit(pn[:, :kp], pw[Ts, :kw])


@reports_progress
def match_partial(
    source: Shape,
    target: Shape,
    *,
    k_whole: int = 80,
    k_init_whole: int = 30,
    n_samples: int = 1500,
    n_outer: int = 2,
    w_descr: float = 1.0,
    w_lap: float = 1e-2,
    w_orient: tuple = (0.1, 1.0),
    n_orient: int = 10,
    k_coarse: int = 50,
    progress=None,
    reject_factor: float = 4.0,
    check_area: bool = True,
    shot_radius: float | None = 0.05,
    shot_k_whole: tuple = (20, 40),
    shot_orient: tuple = (0.1,),
    rigid_candidates: int = 30,
    rigid_accept: float = 0.02,
    rigid_reject: float = 0.15,
    select_candidates: bool = True,
    with_p2p: bool = True,
    remap: bool = True,
    rigid_tight: float = 0.01,
    n_finalists: int = 8,
) -> PartialResult:
    """Map a part (``source``) into a whole (``target``); see the module docstring.

    ``shot_radius``: SHOT support as a fraction of the whole's sqrt(area) (``None``: WKS
    candidates only); ``shot_k_whole``: whole basis sizes of the
    SHOT C-steps; ``shot_orient``: orientation-term weights of the oriented SHOT C-steps
    (each with both signs; ``()`` for none). ``rigid_candidates``: number of global rigid
    placements tried (:mod:`nrp_core.fmaps.partial_rigid`; 0: off); the best one replaces the
    spectral map when its trimmed residual is below ``rigid_accept`` x the whole's sqrt(area)
    (a near-rigid part, e.g. a scan cut from a body, where the spectral map of the distorted
    part basis is far less accurate); then part vertices farther than ``rigid_reject`` x
    sqrt(area) from the whole's surface get -1.

    ``select_candidates`` (with ``rigid_candidates > 0``): instead of trusting the best residual,
    all placements, the spectral map (when it ran) and, with ``with_p2p``, the
    partial-to-partial map are scored by SHOT agreement; the winner is re-mapped by geodesic
    distances to its landmarks (``remap``; landmarks where a placement fits within
    ``rigid_tight`` x sqrt(area)) and bent onto the whole
    (:func:`nrp_core.fmaps.part_candidates.choose_part_map`); ``meta['chosen']`` names it
    (``rigid<k>``, ``spectral`` or ``p2p``); ``n_finalists`` candidates are refined before the
    final choice.
    """
    if check_area and source.area > 1.15 * target.area:
        raise NRPInputError(
            f"partial mode maps a part into a whole, but the source '{source.name}' has {source.area / target.area:.2f} times "
            "the target's area. Fix: swap SOURCE and TARGET, or use --mode partial2partial (or auto)."
        )
    t0 = time.perf_counter()

    def stage(f, m):
        if progress is not None:
            progress(f, m)

    stage(0.05, "eigenbases")
    A_whole = target.area
    sw = _rescaled(target, k_whole, A_whole)
    area_ratio = source.area / A_whole
    k_part_max = int(min(max(k_whole, 10), source.n_vertices - 2))
    sn = _rescaled(source, k_part_max, A_whole)
    r = min(estimate_rank(sn.evals, sw.evals), sn.evals.shape[0])
    solver, _ = _smoother(target, sw, t=0.002)
    rigid_info, rigid_ok = None, False
    if rigid_candidates:
        stage(0.2, "rigid placements")
        rig = rigid_candidate_maps(source, target, n_keep=int(rigid_candidates))
        rigid_info = [{"residual": c["residual"], "scale": c["scale"]} for c in rig]
        rigid_ok = meta_chosen_rigid(rigid_info, rigid_accept)
        if rigid_ok:  # a near-rigid part: the placement's nearest points are the map
            T, dist, cands = rig[0]["T"], rig[0]["dist"], []
    if not rigid_ok:  # spectral partial functional map
        T, dist, C, kp, cands, v = _spectral_map(
            source,
            target,
            sn,
            sw,
            r,
            k_part_max,
            solver,
            area_ratio,
            stage,
            k_whole=k_whole,
            k_init_whole=k_init_whole,
            n_samples=n_samples,
            n_outer=n_outer,
            w_descr=w_descr,
            w_lap=w_lap,
            w_orient=w_orient,
            n_orient=n_orient,
            k_coarse=k_coarse,
            shot_radius=shot_radius,
            shot_k_whole=shot_k_whole,
            shot_orient=shot_orient,
        )
    chosen = "rigid" if rigid_ok else "spectral"
    euclidean = rigid_ok
    scores = None
    if rigid_candidates and select_candidates:
        stage(0.8, "choosing among the candidate maps")
        pool = rigid_pool(rig, rigid_tight)
        if not rigid_ok:
            trusted = dist < 2.0 * np.median(dist)
            pool.append(PartCandidate("spectral", T, trusted, map_scale(source, target, T, trusted)))
        if with_p2p:
            c = p2p_candidate(source, target)
            if c is not None:
                pool.append(c)
        pick = choose_part_map(source, target, pool, remap=remap, n_finalists=n_finalists)
        T, dist, chosen, scores, euclidean = pick.T, pick.dist, pick.chosen, pick.scores, True
    if euclidean:  # rigid or chosen map: its region, and its functional map fitted to the pointwise
        # map on the part's first r functions against the whole's k_whole (the spectral path's sizes)
        v = _area_region(T, sn.mass, sw.mass, solver, area_ratio)
        kp = min(max(int(r), 3), k_part_max)
        C = _fit(sn.evecs[:, :kp], sw.evecs[T, :k_whole])
    med = float(np.median(dist)) + 1e-12
    conf = np.exp(-0.5 * (dist / (2 * med)) ** 2)
    # rigid or chosen: dist is Euclidean (/ sqrt(area)); only points far off the whole's surface
    # (scan debris) are unmatched, a poorly fitting limb keeps its map with a low confidence
    reject = max(reject_factor * med, rigid_reject) if euclidean else reject_factor * med
    T_out = np.where(dist > reject, -1, T)
    region = v > 0.5
    meta = {
        "method": (
            "rigid placements, spectral and partial-to-partial candidates chosen by SHOT agreement, geodesic "
            "re-mapping, elastic fit"
            if scores is not None
            else "partial-fmap (WKS and SHOT C-step candidates, chirality test, SHOT agreement, rectangular ZoomOut, "
            "area-preserving region)"
        ),
        "shot_radius": shot_radius,
        "rank": int(r),
        "k_whole": int(k_whole),
        "k_part": int(kp),
        "area_ratio": float(area_ratio),
        "candidates": [{k: v_ for k, v_ in c.items() if k not in ("C", "T_mid")} for c in cands],
        "n_outer": n_outer,
        "timings": {"total": time.perf_counter() - t0},
        "rigid_placements": rigid_info,
        "rigid_accept": rigid_accept,
        "chosen": chosen,
        "candidate_scores": scores,
    }
    return PartialResult(T_out, conf, region, C, meta)


def _spectral_map(
    source: Shape,
    target: Shape,
    sn: SpectralShape,
    sw: SpectralShape,
    r: int,
    k_part_max: int,
    solver,
    area_ratio: float,
    stage,
    *,
    k_whole,
    k_init_whole,
    n_samples,
    n_outer,
    w_descr,
    w_lap,
    w_orient,
    n_orient,
    k_coarse,
    shot_radius,
    shot_k_whole,
    shot_orient,
):
    """The spectral partial functional map (steps 1-3 of the module docstring).

    Returns ``(T (n_part,) int64, dist (n_part,) float64 spectral residual, C, kp, cands, v (n_whole,))``."""
    stage(0.3, "descriptors")
    lo = float(np.log(max(sw.evals[1], 1e-8)))
    hi = float(np.log(sw.evals[-1]))
    Dn = _wks_over_range(sn.evals[:r], sn.evecs[:, :r], 60, (lo, hi))
    Dw = _wks_over_range(sw.evals, sw.evecs, 60, (lo, hi))
    s_part = farthest_point_samples(sn.vertices, n_samples)
    s_whole = farthest_point_samples(sw.vertices, int(n_samples / max(area_ratio, 0.2)))
    kw0 = min(k_init_whole, k_whole)
    kp0 = min(max(int(round(kw0 * r / k_whole)), 3), k_part_max)
    # C-step candidates: commutativity with both spectra on one scale is itself slanted-diagonal
    Phn, Phw = sn.evecs[:, :kp0], sw.evecs[:, :kw0]
    A = Phn.T @ (sn.mass[:, None] * Dn)
    B = Phw.T @ (sw.mass[:, None] * Dw)
    nrm = np.linalg.norm(A, axis=0) + np.linalg.norm(B, axis=0) + 1e-300
    A, B = A / nrm, B / nrm
    sel = np.linspace(0, Dn.shape[1] - 1, n_orient).astype(int)
    O1 = orientation_operator(sn.vertices, source.faces, Phn, sn.mass, Phn @ A[:, sel])
    O2 = orientation_operator(sw.vertices, target.faces, Phw, sw.mass, Phw @ B[:, sel])
    orient = normalised_pairs(O1, O2)
    C0s = [
        (
            wo,
            sg,
            solve_fm(
                A,
                B,
                sn.evals[:kp0],
                sw.evals[:kw0],
                w_descr=w_descr,
                w_lap=w_lap,
                orient=orient,
                w_orient=wo,
                orient_sign=sg,
            ),
        )
        for wo in w_orient
        for sg in (1.0, -1.0)
    ]
    shot_rows = None
    if shot_radius:  # SHOT C-steps (PFM's descriptor): robust to the cut, unlike the part's WKS
        stage(0.35, "SHOT descriptors")
        Sn, Sw = shot_pair(source, target, float(shot_radius) * target.sqrt_area)
        inner = interior_mask(source, shot_radius * target.sqrt_area)
        shot_rows = s_part[inner[s_part]]
        if shot_rows.size < 20:
            shot_rows = s_part
        for kws in shot_k_whole:
            kws = min(int(kws), k_whole)
            kps = min(max(int(round(kws * r / k_whole)), 3), k_part_max)
            As, Bs = shot_coefficients(
                Sn, Sw, sn.evecs, sn.mass, sw.evecs, sw.mass, kps, kws, part_weight=inner.astype(float)
            )
            C0s.append(
                (
                    "shot",
                    kws,
                    shot_candidate(
                        Sn,
                        Sw,
                        sn.evecs,
                        sn.mass,
                        sw.evecs,
                        sw.mass,
                        kps,
                        kws,
                        r * kws / k_whole,
                        part_weight=inner.astype(float),
                    ),
                )
            )
            if shot_orient:
                Pn, Pw = sn.evecs[:, :kps], sw.evecs[:, :kws]
                fs = np.linspace(0, As.shape[1] - 1, n_orient).astype(int)
                O1s = orientation_operator(sn.vertices, source.faces, Pn, sn.mass, Pn @ As[:, fs])
                O2s = orientation_operator(sw.vertices, target.faces, Pw, sw.mass, Pw @ Bs[:, fs])
                ors = normalised_pairs(O1s, O2s)
                for wo in shot_orient:
                    for sg in (1.0, -1.0):
                        C0s.append(
                            (
                                f"shot{kws}",
                                (wo, sg),
                                solve_fm(
                                    As,
                                    Bs,
                                    sn.evals[:kps],
                                    sw.evals[:kws],
                                    w_descr=w_descr,
                                    w_lap=w_lap,
                                    orient=ors,
                                    w_orient=wo,
                                    orient_sign=sg,
                                ),
                            )
                        )
    stage(0.4, "partial functional maps (candidates)")
    n2 = vertex_normals(sw.vertices, target.faces)
    k_mid = min(k_coarse, k_whole)

    def screen(candidate):  # one thread per candidate (nrp_core.parallel)
        wo, sg, C0 = candidate
        kpc, kwc = C0.shape
        Cm, kp, kw, Ts, dist = _rect_zoomout(
            C0,
            sn.evecs[s_part],
            sw.evecs[s_whole],
            kpc,
            kwc,
            max(k_mid, kwc),
            r * max(k_mid, kwc) / k_whole,
            k_part_max,
        )
        Tfull, _ = nearest_rows(sn.evecs[:, :kp], sw.evecs[s_whole, :kw] @ Cm.T)
        chir = chirality_score(s_whole[Tfull], sn, sw, source.faces, n2, k=max(3, int(20 * r / k_whole)), k2=20)
        kd_p, kd_w = min(kp0, kp), min(kw0, kw)
        dres = float(np.linalg.norm(Cm[:kd_p, :kd_w] @ B[:kd_w] - A[:kd_p]))
        cand = {
            "w_orient": wo,
            "sign": sg,
            "C": Cm,
            "T_mid": s_whole[Tfull],
            "kp": kp,
            "kw": kw,
            "chirality": chir,
            "descr_residual": dres,
        }
        if shot_rows is not None:
            cand["shot_agreement"] = shot_agreement(s_whole[Tfull], Sn, Sw, shot_rows)
        return cand

    cands = parallel_map(screen, C0s)
    ok = [c for c in cands if c["chirality"] > 0.5] or [max(cands, key=lambda c: c["chirality"])]
    best = min(ok, key=lambda c: c["shot_agreement"] if shot_rows is not None else c["descr_residual"])
    C, kp, kw = best["C"], best["kp"], best["kw"]
    v = np.ones(target.n_vertices)
    T = None
    for outer in range(n_outer):
        stage(0.55 + 0.4 * outer / n_outer, f"partial ZoomOut and region, round {outer + 1}")
        reg_s = s_whole[v[s_whole] > 0.5]
        if outer > 0:
            kw, kp = kw0, kp0
            C = _fit(sn.evecs[s_part, :kp], sw.evecs[T[s_part], :kw])
        C, kp, kw, _, _ = _rect_zoomout(C, sn.evecs[s_part], sw.evecs[reg_s], kp, kw, k_whole, r, k_part_max)
        whole_idx = np.flatnonzero(v > 0.5)
        Tl, dist = nearest_rows(sn.evecs[:, :kp], sw.evecs[whole_idx, :kw] @ C.T)
        T = whole_idx[Tl]
        v = _area_region(T, sn.mass, sw.mass, solver, area_ratio)
    return T, dist, C, kp, cands, v


def meta_chosen_rigid(rigid_info: list | None, rigid_accept: float) -> bool:
    """Whether the best rigid placement (``rigid_info`` best first) replaced the spectral map."""
    return bool(rigid_info) and rigid_info[0]["residual"] < rigid_accept


def _area_region(T: np.ndarray, mass_part: np.ndarray, mass_whole: np.ndarray, solver, area_ratio: float) -> np.ndarray:
    """Region step: ``(n_whole,) float64`` 0/1 indicator of the part's image ``T (n_part,)``,
    the hit mass diffused by ``solver`` (closes holes, smooths the boundary: the
    boundary-length regulariser) and thresholded to the part's area share (area term)."""
    hit = np.zeros(mass_whole.shape[0])
    np.add.at(hit, T, mass_part)
    dens = solver.solve(hit)
    order = np.argsort(-dens)
    cum = np.cumsum(mass_whole[order])
    n_keep = int(np.searchsorted(cum, area_ratio * mass_whole.sum()))
    v = np.zeros(mass_whole.shape[0])
    v[order[: n_keep + 1]] = 1.0
    return v


def _fit(phi_src: np.ndarray, phi_tgt_at_T: np.ndarray) -> np.ndarray:
    """Least-squares pull-back ``C (k_src, k_tgt)`` on samples."""
    return np.linalg.lstsq(phi_src, phi_tgt_at_T, rcond=None)[0]
