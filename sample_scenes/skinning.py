"""A bone hierarchy and linear blend skinning.

A :class:`Skeleton` lists bones (name, parent, rest joint position). A pose gives
each bone a local rotation about its joint, plus a rigid transform of the whole
body. Forward kinematics turns that into one affine map per bone, and
:func:`skin` moves rest-space points with the model's smooth per-bone weights:
``x' = sum_b w_b(x) (A_b x + t_b)``. Because weights depend only on the *rest*
position, any point of the rest surface (whatever mesh it belongs to) has one
well-defined posed position: that is what keeps ground truth exact across remeshings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def rotation(axis: np.ndarray | tuple[float, float, float], angle: float) -> np.ndarray:
    """``(3, 3)`` rotation by ``angle`` radians about ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


@dataclass(frozen=True)
class Bone:
    name: str
    parent: int  # -1 for the root; parents come before children
    joint: tuple[float, float, float]  # rest-space pivot, model units


@dataclass(frozen=True)
class Skeleton:
    bones: tuple[Bone, ...]

    @property
    def n_bones(self) -> int:
        return len(self.bones)

    def index(self, name: str) -> int:
        for i, b in enumerate(self.bones):
            if b.name == name:
                return i
        raise KeyError(name)

    def forward(
        self, local: np.ndarray, global_rot: np.ndarray, global_shift: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """World affine maps per bone.

        ``local``: ``(B, 3, 3)`` rotation of each bone about its joint, relative to its
        parent. ``global_rot`` ``(3, 3)`` and ``global_shift`` ``(3,)``: the body's
        rigid motion. Returns ``A (B, 3, 3)``, ``t (B, 3)`` with posed ``x' = A x + t``.
        """
        n = self.n_bones
        A = np.zeros((n, 3, 3))
        t = np.zeros((n, 3))
        for i, bone in enumerate(self.bones):
            j = np.asarray(bone.joint, dtype=np.float64)
            la, lt = local[i], j - local[i] @ j  # rotate about the joint
            if bone.parent < 0:
                A[i] = global_rot @ la
                t[i] = global_rot @ lt + global_shift
            else:
                pa, pt = A[bone.parent], t[bone.parent]
                A[i] = pa @ la
                t[i] = pa @ lt + pt
        return A, t


def skin(points: np.ndarray, weights: np.ndarray, A: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear blend skinning: ``(N, 3)`` rest points, ``(N, B)`` weights -> ``(N, 3)`` posed."""
    per_bone = np.einsum("bij,nj->nbi", A, points) + t[None, :, :]
    return np.einsum("nb,nbi->ni", weights, per_bone)
