"""Colours that make a correspondence visible (pure numpy, no bpy).

The reference mesh is coloured by a smooth function of its normalised coordinates;
every other mesh takes the colour of the vertex it is matched to, so matched
vertices share a colour, and unmatched ones are grey. Colours are scene-linear
RGBA ``float32``, as Blender's FLOAT_COLOR attributes store them.
"""

from __future__ import annotations

import numpy as np

#: Linear RGBA for vertices without a counterpart.
UNMATCHED = np.array([0.18, 0.18, 0.18, 1.0], dtype=np.float32)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded ``[0, 1]`` values to scene-linear (same shape, float64)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def coordinate_colors(vertices: np.ndarray) -> np.ndarray:
    """``(n, 3)`` positions -> ``(n, 4) float32`` linear RGBA, smooth over the surface.

    Each axis of the bounding box is mapped to one channel (x -> red, y -> green,
    z -> blue), kept away from black and white so every vertex is distinguishable
    under shading.
    """
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    x = (v - lo) / np.where(hi - lo > 0, hi - lo, 1.0)
    rgb = srgb_to_linear(0.12 + 0.8 * x)
    out = np.ones((v.shape[0], 4), dtype=np.float32)
    out[:, :3] = rgb
    return out


def label_colors(labels: np.ndarray) -> np.ndarray:
    """``(n,)`` int labels (-1 none) -> ``(n, 4) float32`` linear RGBA, one hue per label."""
    labels = np.asarray(labels, dtype=np.int64)
    golden = 0.618033988749895
    h = (np.maximum(labels, 0) * golden) % 1.0
    # HSV (s=0.65, v=0.9) -> RGB, vectorised.
    s, val = 0.65, 0.9
    i = np.floor(h * 6).astype(int) % 6
    f = h * 6 - np.floor(h * 6)
    p, q, t = val * (1 - s), val * (1 - s * f), val * (1 - s * (1 - f))
    r = np.choose(i, [val, q, p, p, t, val])
    g = np.choose(i, [t, val, val, q, p, p])
    b = np.choose(i, [p, p, t, val, val, q])
    out = np.ones((labels.shape[0], 4), dtype=np.float32)
    out[:, :3] = srgb_to_linear(np.stack([r, g, b], axis=1))
    out[labels < 0] = UNMATCHED
    return out


def pull_colors(reference_colors: np.ndarray, match: np.ndarray) -> np.ndarray:
    """Colour each vertex like its matched reference vertex: ``(n,) int`` -> ``(n, 4)``."""
    match = np.asarray(match, dtype=np.int64)
    out = np.tile(UNMATCHED, (match.shape[0], 1))
    ok = match >= 0
    out[ok] = reference_colors[match[ok]]
    return out
