"""Implicit shapes: smooth unions of simple primitives, each owned by one bone.

Every primitive is a signed-distance-like function (negative inside, model units).
A :class:`Model` folds them with the polynomial smooth minimum, so the surface is
smooth where parts meet, and it also gives per-bone *skinning weights* as a softmax of
the primitives' distances: a point on a leg belongs to the leg bones, a point where
the leg meets the torso is shared smoothly. All functions are vectorised over points
``(N, 3) float64``; the Python loop runs over the (few) primitives only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum of ``a`` and ``b`` with blend radius ``k`` (units of a, b)."""
    if k <= 0:
        return np.minimum(a, b)
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


@dataclass(frozen=True)
class Capsule:
    """Tapered capsule from ``a`` (radius ``ra``) to ``b`` (radius ``rb``), model units."""

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    ra: float
    rb: float

    def sdf(self, p: np.ndarray) -> np.ndarray:
        a = np.asarray(self.a)
        ab = np.asarray(self.b) - a
        t = np.clip(((p - a) @ ab) / float(ab @ ab), 0.0, 1.0)
        return np.linalg.norm(p - a - t[:, None] * ab, axis=1) - (self.ra + t * (self.rb - self.ra))

    def bounds(self) -> np.ndarray:
        r = max(self.ra, self.rb)
        pts = np.array([self.a, self.b], dtype=np.float64)
        return np.array([pts.min(0) - r, pts.max(0) + r])


@dataclass(frozen=True)
class Ellipsoid:
    """Axis-aligned (in the frame ``rot``) ellipsoid with semi-axes ``radii`` at ``center``.

    ``rot`` is a 3x3 rotation (rows: the ellipsoid's axes in model coordinates). The
    distance is the usual first-order approximation (exact on the surface's zero set).
    """

    center: tuple[float, float, float]
    radii: tuple[float, float, float]
    rot: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def sdf(self, p: np.ndarray) -> np.ndarray:
        q = (p - np.asarray(self.center)) @ np.asarray(self.rot).T
        r = np.asarray(self.radii)
        k0 = np.linalg.norm(q / r, axis=1)
        k1 = np.linalg.norm(q / (r * r), axis=1)
        return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)

    def bounds(self) -> np.ndarray:
        r = max(self.radii)
        c = np.asarray(self.center)
        return np.array([c - r, c + r])


@dataclass(frozen=True)
class RoundBox:
    """Box of half-sizes ``half`` with corner radius ``radius`` at ``center`` (frame ``rot``)."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]
    radius: float
    rot: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def sdf(self, p: np.ndarray) -> np.ndarray:
        q = np.abs((p - np.asarray(self.center)) @ np.asarray(self.rot).T) - np.asarray(self.half)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        inside = np.minimum(q.max(axis=1), 0.0)
        return outside + inside - self.radius

    def bounds(self) -> np.ndarray:
        r = float(np.linalg.norm(self.half)) + self.radius
        c = np.asarray(self.center)
        return np.array([c - r, c + r])


@dataclass(frozen=True)
class Torus:
    """Torus around the z axis of frame ``rot`` at ``center``: ring radius ``R``, tube ``r``."""

    center: tuple[float, float, float]
    R: float
    r: float
    rot: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def sdf(self, p: np.ndarray) -> np.ndarray:
        q = (p - np.asarray(self.center)) @ np.asarray(self.rot).T
        ring = np.linalg.norm(q[:, :2], axis=1) - self.R
        return np.sqrt(ring * ring + q[:, 2] ** 2) - self.r

    def bounds(self) -> np.ndarray:
        c = np.asarray(self.center)
        return np.array([c - self.R - self.r, c + self.R + self.r])


@dataclass(frozen=True)
class Part:
    """One primitive of a model: its shape, the bone that carries it, its blend radius.

    Parts of one ``chain`` (e.g. the phalanges of a finger) are blended in order, each
    with its own ``blend``; every chain other than chain 0 is then blended with chain 0
    only (the body), with the ``blend`` of its first part. So neighbouring fingers or
    legs never fuse with each other, only with the body they hang from.
    """

    prim: object
    bone: int
    blend: float
    chain: int = 0


@dataclass
class Model:
    """A smooth union of :class:`Part` s.

    ``weight_temperature`` (model units) sets how wide the skinning blend is around a
    joint: weights are ``softmax(-d_i / T)`` over primitives, summed per bone.
    """

    parts: list[Part]
    n_bones: int
    weight_temperature: float = 0.03
    name: str = "model"

    def distances(self, p: np.ndarray) -> np.ndarray:
        """``(N, P) float64``: each primitive's signed distance at each point."""
        p = np.asarray(p, dtype=np.float64)
        return np.stack([part.prim.sdf(p) for part in self.parts], axis=1)

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """``(N,) float64`` implicit value at points ``(N, 3)``: negative inside."""
        d = self.distances(p)
        chains: dict[int, np.ndarray] = {}
        first_blend: dict[int, float] = {}
        for i, part in enumerate(self.parts):
            if part.chain not in chains:
                chains[part.chain] = d[:, i]
                first_blend[part.chain] = part.blend
            else:
                chains[part.chain] = smin(chains[part.chain], d[:, i], part.blend)
        body = chains[self.parts[0].chain]
        out = body
        for c, dc in chains.items():
            if c != self.parts[0].chain:
                out = np.minimum(out, smin(body, dc, first_blend[c]))
        return out

    def gradient(self, p: np.ndarray, eps: float = 1e-4) -> np.ndarray:
        """``(N, 3)`` central-difference gradient of :meth:`sdf`."""
        g = np.empty((p.shape[0], 3))
        for axis in range(3):
            e = np.zeros(3)
            e[axis] = eps
            g[:, axis] = (self.sdf(p + e) - self.sdf(p - e)) / (2 * eps)
        return g

    def project(self, p: np.ndarray, iterations: int = 3) -> np.ndarray:
        """Move points onto the zero set by Newton steps along the gradient."""
        p = np.array(p, dtype=np.float64)
        for _ in range(iterations):
            f = self.sdf(p)
            g = self.gradient(p)
            p -= (f / np.maximum((g * g).sum(1), 1e-12))[:, None] * g
        return p

    def bone_weights(self, p: np.ndarray) -> np.ndarray:
        """``(N, n_bones) float64`` skinning weights, rows sum to 1, smooth in ``p``."""
        d = self.distances(p)
        z = -(d - d.min(axis=1, keepdims=True)) / self.weight_temperature
        w = np.exp(z)
        w /= w.sum(axis=1, keepdims=True)
        bones = np.array([part.bone for part in self.parts])
        out = np.zeros((p.shape[0], self.n_bones))
        for b in range(self.n_bones):
            sel = bones == b
            if sel.any():
                out[:, b] = w[:, sel].sum(axis=1)
        return out

    def bounds(self) -> np.ndarray:
        """``(2, 3)`` axis-aligned box holding every primitive."""
        b = np.stack([part.prim.bounds() for part in self.parts])
        return np.array([b[:, 0].min(0), b[:, 1].max(0)])

    def bound_corners(self) -> np.ndarray:
        """``(8 P, 3)`` corners of every primitive's box (for boxes in rotated frames)."""
        out = []
        for part in self.parts:
            lo, hi = part.prim.bounds()
            for i in range(8):
                out.append([hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1], hi[2] if i & 4 else lo[2]])
        return np.array(out)
