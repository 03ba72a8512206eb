"""Laplace-Beltrami operators and their eigenbases."""

from nrp_core.spectral.eigen import Eigenbasis, eigenbasis
from nrp_core.spectral.laplacian import laplacian

__all__ = ["laplacian", "eigenbasis", "Eigenbasis"]
