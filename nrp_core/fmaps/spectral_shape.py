"""Unit-area spectral data of a shape (:class:`SpectralShape`) and WKS descriptors of a pair
on one shared energy range (:func:`descriptors`).

Scaling a shape to unit area (``evals * area``, ``evecs * sqrt(area)``, ``mass / area``,
vertices centred and divided by ``sqrt(area)``) makes every weight and length of the
matchers scale-free.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from nrp_core.descriptors.wks import wks_from_spectrum
from nrp_core.mesh.shape import Shape
from nrp_core.progress import tick
from nrp_core.spectral import eigenbasis

if TYPE_CHECKING:
    from nrp_core.cache import DiskCache


@dataclass
class SpectralShape:
    """Unit-area spectral data of a shape: ``evals (k,)``, ``evecs (n, k)`` M-orthonormal for
    ``mass (n,)`` (unit total area), ``vertices (n, 3)`` scaled to unit area."""

    shape: Shape
    evals: np.ndarray
    evecs: np.ndarray
    mass: np.ndarray
    vertices: np.ndarray


def spectral(shape: Shape, k: int, cache: "DiskCache | str | os.PathLike | bool | None" = None) -> SpectralShape:
    """Unit-area spectral data with ``k`` eigenpairs (memoised and disk-cached by
    :func:`nrp_core.spectral.eigenbasis`; ``cache`` as there: None = ``$NRP_CACHE_DIR`` or the
    per-user cache, a folder, a :class:`~nrp_core.cache.DiskCache`, or False for none)."""

    eb = eigenbasis(shape, k, cache=cache)
    a = shape.area
    s = np.sqrt(a)
    return SpectralShape(
        shape,
        np.asarray(eb.evals) * a,
        np.asarray(eb.evecs) * s,
        np.asarray(eb.mass) / a,
        (shape.vertices - shape.vertices.mean(0)) / s,
    )


def descriptors(sp1: SpectralShape, sp2: SpectralShape, n_energies: int = 100, k_descr: int | None = None):
    """WKS (:mod:`nrp_core.descriptors.wks`, pyFM's 7-sigma rule) of both shapes on one shared
    log-energy range: ``(D1 (n1, n_energies), D2 (n2, n_energies)) float64``.

    The range runs from the smallest non-zero unit-area eigenvalue of either shape to the
    smaller of the two largest, so both shapes see the same band-pass filters.
    """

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
