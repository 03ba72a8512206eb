"""Pictures of results without Blender: coloured meshes and curves through matplotlib.

(The Blender extension renders with Cycles; this module is for the CLI, reports and
headless pipelines that have no bpy.) matplotlib is the optional ``plot`` extra.
"""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.fileio import atomic_path


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise NRPInputError("pictures need matplotlib. Fix: pip install 'nrp[plot]' (or matplotlib).") from None
    return plt


def correspondence_colors(vertices: np.ndarray) -> np.ndarray:
    """A smooth ``(n, 3)`` RGB in [0, 1] from positions normalised to their bounding box."""
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(0), v.max(0)
    c = (v - lo) / np.where(hi > lo, hi - lo, 1.0)
    return 0.15 + 0.8 * c


def colors_through_map(target_colors: np.ndarray, vertex_map: np.ndarray, missing=(0.55, 0.55, 0.55)) -> np.ndarray:
    """Source colours ``(n_source, 3)``: the colour of each source vertex's matched target vertex."""
    m = np.asarray(vertex_map, dtype=np.int64)
    out = np.tile(np.asarray(missing, dtype=np.float64), (len(m), 1))
    ok = m >= 0
    out[ok] = target_colors[m[ok]]
    return out


def render_meshes(
    path: str | os.PathLike,
    meshes: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, str]],
    *,
    elev: float = 15.0,
    azim: float = -60.0,
    up: str = "z",
    size: float = 4.0,
    dpi: int = 110,
) -> None:
    """Write a PNG with one panel per ``(vertices (n,3), faces (m,3), vertex_colors (n,3), title)``.

    Faces take the mean colour of their corners, shaded by a headlight (Lambert).
    """
    plt = _pyplot()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(size * len(meshes), size), dpi=dpi)
    for i, (v, f, col, title) in enumerate(meshes):
        v = np.asarray(v, dtype=np.float64)
        if up == "y":
            v = v[:, [0, 2, 1]] * [1, -1, 1]
        ax = fig.add_subplot(1, len(meshes), i + 1, projection="3d")
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        e, a = np.radians(elev), np.radians(azim)
        view = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        shade = 0.35 + 0.65 * np.abs(n @ view)
        fc = np.clip(np.asarray(col)[f].mean(1) * shade[:, None], 0, 1)
        ax.add_collection3d(Poly3DCollection(tri, facecolors=fc, edgecolors="none", linewidths=0))
        c = (v.max(0) + v.min(0)) / 2
        r = 0.4 * (v.max(0) - v.min(0)).max()
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.view_init(elev=elev, azim=azim)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
        ax.set_title(title, fontsize=10)
    fig.subplots_adjust(left=0, right=1, top=0.92, bottom=0, wspace=0)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def plot_curves(
    path: str | os.PathLike,
    curves: Sequence[tuple[np.ndarray, np.ndarray, str]],
    *,
    xlabel: str = "geodesic error / sqrt(area)",
    ylabel: str = "fraction of points",
    title: str = "Princeton cumulative error curve",
) -> None:
    """Write a PNG of ``(x, y, label)`` curves (e.g. Princeton curves of several methods)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=110)
    for x, y, label in curves:
        ax.plot(x, y, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1.01)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
