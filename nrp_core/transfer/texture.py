"""Bake a source image texture into the target's own UV layout through a map.

Every texel of the output image that a target UV triangle covers gets the colour
the source texture has at the corresponding source surface point: the texel's
barycentric position in the target's UV triangle interpolates the source UVs that
:func:`nrp_core.transfer.uv.transfer_uvs` gives the triangle's corners, and the source
image is sampled there (bilinear). Rasterisation is vectorised over all triangles.
"""

from __future__ import annotations

import numpy as np

from nrp_core.errors import NRPInputError


def sample_bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample ``image`` ``(H, W, C)`` at ``uv`` ``(n, 2)`` in [0, 1] (v up, like Blender): ``(n, C)``."""
    h, w = image.shape[:2]
    x = np.clip(uv[:, 0] * w - 0.5, 0, w - 1)
    y = np.clip((1.0 - uv[:, 1]) * h - 0.5, 0, h - 1)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    img = image.astype(np.float64)
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bot = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bot * fy


def rasterize_uv(tri_uv: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Texels covered by UV triangles ``(m, 3, 2)`` on an image of ``size`` (H, W).

    Returns ``(pixel (p, 2) int64 row/col, tri (p,) int64, bary (p, 3) float64)``; a texel
    is covered when its centre lies in the triangle (first triangle wins on overlaps).
    """
    h, w = size
    ok = np.all(np.isfinite(tri_uv), axis=(1, 2))
    idx = np.flatnonzero(ok)
    t = tri_uv[idx]
    px = np.stack([t[..., 0] * w - 0.5, (1.0 - t[..., 1]) * h - 0.5], -1)  # (m, 3, 2) in pixel coords (x, y)
    lo = np.clip(np.floor(px.min(1)), 0, [w - 1, h - 1]).astype(np.int64)
    hi = np.clip(np.ceil(px.max(1)), 0, [w - 1, h - 1]).astype(np.int64)
    nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    counts = nx * ny
    tri = np.repeat(np.arange(len(idx)), counts)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    local = np.arange(tri.size) - start[tri]
    xs = lo[tri, 0] + local % nx[tri]
    ys = lo[tri, 1] + local // nx[tri]
    a, b, c = px[tri, 0], px[tri, 1], px[tri, 2]
    p = np.stack([xs, ys], 1).astype(np.float64)
    v0, v1, v2 = b - a, c - a, p - a
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        bb = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / den
        cc = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / den
    aa = 1 - bb - cc
    eps = -1e-9
    inside = (den != 0) & (aa >= eps) & (bb >= eps) & (cc >= eps)
    pix = np.stack([ys[inside], xs[inside]], 1)
    tri_in = idx[tri[inside]]
    bary = np.stack([aa[inside], bb[inside], cc[inside]], 1)
    flat = pix[:, 0] * w + pix[:, 1]
    _, first = np.unique(flat, return_index=True)
    return pix[first], tri_in[first], bary[first]


def bake_texture(
    target_tri_uv: np.ndarray,
    source_tri_uv: np.ndarray,
    source_image: np.ndarray,
    size: tuple[int, int],
    background: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Bake ``source_image`` ``(H_s, W_s, C)`` into the target's UV layout.

    ``target_tri_uv``: ``(m_t, 3, 2)`` the target's own UVs per triangle corner;
    ``source_tri_uv``: ``(m_t, 3, 2)`` the source UVs transferred to those corners (NaN
    where no counterpart). Returns ``(image (H, W, C) float64, coverage (H, W) bool)``.
    """
    if source_image.ndim != 3:
        raise NRPInputError(
            f"the texture has shape {source_image.shape}; expected (height, width, channels). Fix: pass an RGB(A) image."
        )
    if target_tri_uv.shape != source_tri_uv.shape:
        raise NRPInputError(
            "target and transferred UVs differ in shape. Fix: pass one (m, 3, 2) array each for the target's triangles."
        )
    h, w = size
    out = np.full((h, w, source_image.shape[2]), background, dtype=np.float64)
    cov = np.zeros((h, w), dtype=bool)
    usable = np.all(np.isfinite(source_tri_uv), axis=(1, 2))
    tuv = np.where(usable[:, None, None], target_tri_uv, np.nan)
    pix, tri, bary = rasterize_uv(tuv, size)
    if tri.size:
        suv = np.einsum("pj,pjd->pd", bary, source_tri_uv[tri])
        out[pix[:, 0], pix[:, 1]] = sample_bilinear(source_image, suv)
        cov[pix[:, 0], pix[:, 1]] = True
    return out, cov
