"""The Laplace-Beltrami eigenvalue descriptor of the "Non-Rigid Puzzles without Template" thesis.

What the thesis says (section 4.3 and abstract): following "Learning Spectral
Unions of Partial Deformable 3D Shapes", eigenvalues carry shape information, and
"only adding the diagonalized matrix of eigenvalues as one of the descriptors was
decided"; it is used beside SHOT, HKS, Gaussian curvature and geodesic distance.
The thesis gives no formula, so this module exposes the readings of that sentence, all on the
*unit-area* spectrum (``lam~ = lam A``, ``phi~ = phi sqrt(A)``) so they are
invariant under rigid motion and uniform scaling:

- ``mode="functions"`` (the literal reading): the descriptor whose spectral
  coefficients ``phi^T M D`` are the diagonal matrix ``diag(lam~)``, i.e. the ``k``
  functions ``D[:, i] = lam~_i phi~_i``, ``(n, k)``. These depend on each
  eigenvector's sign (fixed deterministically per shape, not consistently between
  shapes), so they only make sense where the matcher solves for the functional map
  ``C`` including signs (the NRP/PFM ``C``-step does).
- ``mode="vertex"`` (default): the sign-free per-vertex version,
  ``D[x, i] = lam~_i phi~_i(x)^2``, ``(n, k)``: the eigenvalue-weighted spectral energy
  of each vertex, usable for pointwise matching and by :mod:`combined`.
- ``mode="shape"``: the spectrum itself as a per-shape signature,
  ``lam~_i / (4 pi)``, ``(k,)`` (Weyl's law makes entry ``i`` close to ``i`` on any
  surface); the eigenvalue sequence that spectral-union methods compare.

``skip_zero=True`` drops the constant eigenpairs (one per connected component).
"""

from __future__ import annotations

import numpy as np

from nrp_core.descriptors.hks import ZERO_EIGENVALUE_REL
from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape
from nrp_core.spectral.eigen import Eigenbasis, as_eigenbasis

MODES = ("vertex", "functions", "shape")


def eigenvalue_descriptor(
    shape: Shape | Eigenbasis,
    k: int = 30,
    *,
    mode: str = "vertex",
    skip_zero: bool = True,
) -> np.ndarray:
    """Eigenvalue descriptor (see module doc): ``(n, k') float64``, or ``(k',)`` for ``mode="shape"``.

    ``k``: eigenpairs used (``k' = k`` minus the zero ones when ``skip_zero``).
    ``shape``: a :class:`Shape` or an :class:`Eigenbasis` (its first ``k`` pairs).
    """
    if mode not in MODES:
        raise NRPInputError(f"unknown eigenvalue-descriptor mode '{mode}'. Fix: use one of {', '.join(MODES)}.")
    if k < 1:
        raise NRPInputError(f"k must be >= 1, got {k}. Fix: e.g. k=30.")
    basis = as_eigenbasis(shape, k + 4 if skip_zero else k)  # room for the zero eigenvalues
    area = basis.area
    ev = basis.evals * area
    idx = np.arange(basis.k)
    if skip_zero:
        idx = idx[ev > ZERO_EIGENVALUE_REL * float(ev.max(initial=0.0))]
    idx = idx[:k]
    lam = ev[idx]
    if mode == "shape":
        return lam / (4.0 * np.pi)
    phi = basis.evecs[:, idx] * np.sqrt(area)
    if mode == "functions":
        return phi * lam[None, :]
    return phi**2 * lam[None, :]


def eigenvalue_spectrum(shape: Shape | Eigenbasis, k: int = 30, *, skip_zero: bool = True) -> np.ndarray:
    """``(k',) float64`` unit-area spectrum ``lam A / (4 pi)`` (``mode="shape"``)."""
    return eigenvalue_descriptor(shape, k, mode="shape", skip_zero=skip_zero)
