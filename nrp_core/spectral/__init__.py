"""Laplace-Beltrami operators and their eigenbases."""

from nrp_core.spectral.eigen import Eigenbasis, as_eigenbasis, eigenbasis, solve_eigenpairs
from nrp_core.spectral.laplacian import METHODS as LAPLACIAN_METHODS
from nrp_core.spectral.laplacian import laplacian, resolve_method, stiffness_and_mass

__all__ = [
    "laplacian",
    "stiffness_and_mass",
    "resolve_method",
    "LAPLACIAN_METHODS",
    "eigenbasis",
    "as_eigenbasis",
    "solve_eigenpairs",
    "Eigenbasis",
]
