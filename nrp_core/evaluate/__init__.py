"""Evaluation of correspondences: geodesic error, Princeton curve, overlap scores, plots."""

from nrp_core.evaluate.geodesic_rows import GeodesicRows
from nrp_core.evaluate.metrics import (
    evaluate_map,
    geodesic_diameter,
    overlap_scores,
    pointwise_geodesic_error,
    princeton_curve,
)

__all__ = [
    "GeodesicRows",
    "evaluate_map",
    "geodesic_diameter",
    "overlap_scores",
    "pointwise_geodesic_error",
    "princeton_curve",
]
