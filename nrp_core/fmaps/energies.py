"""Quadratic functional-map energies and their exact least-squares solve.

All terms are linear in ``C (k1, k2)`` (pull-back convention, see
:mod:`nrp_core.fmaps.conversions`), so ``E(C) = sum_t w_t ||C P_t - Q_t C - R_t||_F^2``
plus a diagonal Laplacian-commutativity term is minimised exactly by one dense normal-
equation solve in ``k1*k2`` unknowns (a dense ``(k1*k2)^2`` system, hence the small k, k <= 60).

Terms:
- descriptor preservation ``||C B - A||``: ``A (k1, q)`` source, ``B (k2, q)`` target
  descriptor coefficients;
- Laplacian commutativity ``||C diag(l2) - diag(l1) C||``: eigenvalues normalised;
- orientation ``||C O2_f - O1_f C||`` for operators ``O_f`` (see :func:`orientation_operator`),
  ``sign=-1`` gives the orientation-REVERSING variant (used to build the flipped candidate);
- landmarks are extra descriptor columns (indicator / heat functions), see ``match``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from nrp_core.progress import tick


def orientation_operator(
    vertices: np.ndarray,
    faces: np.ndarray,
    phi: np.ndarray,
    mass: np.ndarray,
    fields: np.ndarray,
    grad: sp.spmatrix | None = None,
) -> list[np.ndarray]:
    """Reduced orientation operators, one ``(k, k) float64`` per function in ``fields (n, q)``.

    ``O_f[i, j] = int phi_i <n x grad f, grad phi_j> dA``: the operator ``g -> <grad f x grad g, n>``
    projected on the basis. It changes sign under orientation-reversing maps (left/right flips).
    """
    import igl

    if grad is None:
        grad = igl.grad(vertices, faces)
    m = faces.shape[0]
    v0, v1, v2 = (vertices[faces[:, i]] for i in range(3))
    normals = np.cross(v1 - v0, v2 - v0)
    areas = 0.5 * np.linalg.norm(normals, axis=1)
    normals = normals / np.maximum(2 * areas, 1e-300)[:, None]
    gphi = np.asarray(grad @ phi).reshape(3, m, -1)  # (3, m, k)
    gf = np.asarray(grad @ fields).reshape(3, m, -1)  # (3, m, q)
    mean_phi = phi[faces].mean(axis=1)  # (m, k)
    weighted = areas[:, None] * mean_phi  # (m, k)
    ops = []
    for c in range(fields.shape[1]):
        X = np.cross(normals, gf[:, :, c].T)  # (m, 3)
        xdot = np.einsum("md,dmk->mk", X, gphi)
        ops.append(weighted.T @ xdot)
        tick(detail="orientation operators")
    return ops


def solve_fm(
    A: np.ndarray,
    B: np.ndarray,
    evals1: np.ndarray,
    evals2: np.ndarray,
    *,
    w_descr: float = 1.0,
    w_lap: float = 1e-2,
    orient: list[tuple[np.ndarray, np.ndarray]] | None = None,
    w_orient: float = 0.0,
    orient_sign: float = 1.0,
    w_ortho_prior: float = 0.0,
    dcomm: list[tuple[np.ndarray, np.ndarray]] | None = None,
    w_dcomm: float = 0.0,
) -> np.ndarray:
    """Exact minimiser ``C (k1, k2)`` of the quadratic energy described in the module docstring
    (:func:`normal_equations`, then one dense solve)."""
    H, g = normal_equations(
        A,
        B,
        evals1,
        evals2,
        w_descr=w_descr,
        w_lap=w_lap,
        orient=orient,
        w_orient=w_orient,
        orient_sign=orient_sign,
        w_ortho_prior=w_ortho_prior,
        dcomm=dcomm,
        w_dcomm=w_dcomm,
    )
    return solve_normal_equations(H, g, A.shape[0], B.shape[0])


def solve_normal_equations(H: np.ndarray, g: np.ndarray, k1: int, k2: int) -> np.ndarray:
    """``C (k1, k2)`` from the normal equations ``H vec_r(C) = g`` (tiny ridge for safety)."""
    c = np.linalg.solve(H + 1e-10 * np.eye(H.shape[0]), g)
    return c.reshape(k1, k2)


def add_descriptor_terms(
    H: np.ndarray, g: np.ndarray, A: np.ndarray, B: np.ndarray, w: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Normal equations with ``w ||C B - A||^2`` added for extra descriptor columns
    ``A (k1, q)``, ``B (k2, q)``: new ``(H, g)``; the inputs are not modified."""
    k1 = A.shape[0]
    return H + w * np.kron(np.eye(k1), B @ B.T), g + w * (A @ B.T).reshape(-1)


def normal_equations(
    A: np.ndarray,
    B: np.ndarray,
    evals1: np.ndarray,
    evals2: np.ndarray,
    *,
    w_descr: float = 1.0,
    w_lap: float = 1e-2,
    orient: list[tuple[np.ndarray, np.ndarray]] | None = None,
    w_orient: float = 0.0,
    orient_sign: float = 1.0,
    w_ortho_prior: float = 0.0,
    dcomm: list[tuple[np.ndarray, np.ndarray]] | None = None,
    w_dcomm: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Normal equations ``(H (k1 k2, k1 k2), g (k1 k2,))`` of the energy in the module docstring.

    ``A (k1, q)``, ``B (k2, q)``: descriptor coefficients; ``evals1 (k1,)``, ``evals2 (k2,)``;
    ``orient``: list of ``(O1 (k1,k1), O2 (k2,k2))`` pairs. Columns of A/B are expected to be
    normalised by the caller. Row-major ``vec(C)``. ``dcomm``: ``(D1 (k1,k1), D2 (k2,k2))``
    pairs of reduced multiplication operators (:func:`multiplication_operator`) for the
    descriptor-commutativity term ``||C D2 - D1 C||`` with weight ``w_dcomm``.
    """
    k1, k2 = A.shape[0], B.shape[0]
    n = k1 * k2
    I1, I2 = np.eye(k1), np.eye(k2)
    # ||C B - A||^2: vec_r(C B) = (I1 kron B^T) vec_r(C)
    H = np.zeros((n, n))
    g = np.zeros(n)
    BBt = B @ B.T
    H += w_descr * np.kron(I1, BBt)
    g += w_descr * (A @ B.T).reshape(-1)
    # Laplacian commutativity: diagonal
    l1 = evals1 / max(evals1.max(), evals2.max(), 1e-12)
    l2 = evals2 / max(evals1.max(), evals2.max(), 1e-12)
    H[np.diag_indices(n)] += w_lap * ((l2[None, :] - l1[:, None]) ** 2).reshape(-1)
    if orient and w_orient > 0:
        # ||C O2 - s O1 C||^2 with vec_r(C O2) = (I1 kron O2^T) c and vec_r(O1 C) = (O1 kron I2) c;
        # K^T K expands into Kronecker products of k x k matrices (no n x n products)
        XtX = sum(O2 @ O2.T for _, O2 in orient)
        YtY = sum(O1.T @ O1 for O1, _ in orient)
        cross = sum(np.kron(O1, O2) for O1, O2 in orient)  # X^T Y; Y^T X is its transpose
        H += (w_orient / len(orient)) * (np.kron(I1, XtX) + np.kron(YtY, I2) - orient_sign * (cross + cross.T))
    if dcomm and w_dcomm > 0:
        H += (w_dcomm / len(dcomm)) * _commutator_gram(dcomm, 1.0, I1, I2)
    if w_ortho_prior > 0:
        H[np.diag_indices(n)] += w_ortho_prior
    return H, g


def _commutator_gram(
    pairs: list[tuple[np.ndarray, np.ndarray]], sign: float, I1: np.ndarray, I2: np.ndarray
) -> np.ndarray:
    """Gram matrix of ``sum_f ||C O2_f - sign O1_f C||^2`` in row-major ``vec(C)``: ``(k1 k2, k1 k2)``."""
    XtX = sum(O2 @ O2.T for _, O2 in pairs)
    YtY = sum(O1.T @ O1 for O1, _ in pairs)
    cross = sum(np.kron(O1, O2) for O1, O2 in pairs)
    return np.kron(I1, XtX) + np.kron(YtY, I2) - sign * (cross + cross.T)


def normalised_pairs(ops1: list[np.ndarray], ops2: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Operator pairs ``[(O1 / s, O2 / s), ...]`` with ``s`` the pair's mean Frobenius norm, so
    that energy weights are scale-free (``ops1``, ``ops2``: matching lists of square arrays)."""
    out = []
    for o1, o2 in zip(ops1, ops2):
        sc = 0.5 * (np.linalg.norm(o1) + np.linalg.norm(o2)) + 1e-300
        out.append((o1 / sc, o2 / sc))
    return out


def multiplication_operator(phi: np.ndarray, mass: np.ndarray, fields: np.ndarray) -> list[np.ndarray]:
    """Reduced multiplication operators ``D_f = Phi^T M diag(f) Phi``, one ``(k, k)`` per column of ``fields (n, q)``.

    ``phi (n, k)`` M-orthonormal for ``mass (n,)``. Descriptor commutativity ``C D2_f = D1_f C``
    holds for the functional map of any map that preserves ``f``.
    """
    return [phi.T @ ((mass * fields[:, c])[:, None] * phi) for c in range(fields.shape[1])]
