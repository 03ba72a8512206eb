"""The two sample bodies: a four-legged creature and a five-fingered hand.

Each body is an implicit :class:`~sample_scenes.sdf.Model` (primitives owned by
bones), a :class:`~sample_scenes.skinning.Skeleton`, a pose sampler, and the rest-space
frames of its *repeated parts* (the four legs are translated copies of one leg; the
four long fingers are rigidly moved copies of one finger). Coordinates: model units
(the creature is about 2 long, the hand about 0.9), x forward / right, z up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sample_scenes.sdf import Capsule, Ellipsoid, Model, Part, RoundBox
from sample_scenes.skinning import Bone, Skeleton, rotation


@dataclass
class Body:
    """A posable implicit body.

    ``instances``: for each repeated part, ``(origin (3,), frame (3, 3))`` in rest space;
    a rest point ``p`` of instance ``i`` corresponds to
    ``frame_j @ frame_i.T @ (p - origin_i) + origin_j`` on instance ``j``.
    ``instance_axis``: per instance, the part's axis (unit, rest space) used with
    ``instance_cut`` (model units along the axis from the origin) to cut the part off.
    """

    name: str
    model: Model
    skeleton: Skeleton
    spacing_small: float
    instances: list[tuple[np.ndarray, np.ndarray]]
    instance_axis: list[np.ndarray]
    instance_cut: float
    instance_names: list[str]

    def sample_pose(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError


# ----------------------------------------------------------------------------- creature
HIPS = {
    "front_left": (0.38, 0.14),
    "front_right": (0.38, -0.14),
    "back_left": (-0.38, 0.14),
    "back_right": (-0.38, -0.14),
}
HIP_Z, KNEE_Z, TORSO_Z = 0.49, 0.29, 0.62  # hip pivot where the leg leaves the torso


def _leg_parts(x: float, y: float, upper: int, lower: int, chain: int) -> list[Part]:
    return [
        Part(Capsule((x, y, HIP_Z - 0.02), (x, y, KNEE_Z), 0.075, 0.06), upper, 0.07, chain),
        Part(Capsule((x, y, KNEE_Z), (x + 0.01, y, 0.07), 0.06, 0.05), lower, 0.03, chain),
        Part(Ellipsoid((x + 0.04, y, 0.055), (0.075, 0.05, 0.045)), lower, 0.04, chain),
    ]


class Creature(Body):
    def __init__(self) -> None:
        bones = [
            Bone("torso", -1, (0.0, 0.0, TORSO_Z)),
            Bone("neck", 0, (0.45, 0.0, 0.70)),
            Bone("head", 1, (0.72, 0.0, 0.93)),
            Bone("tail", 0, (-0.55, 0.0, 0.68)),
            Bone("tail_tip", 3, (-0.80, 0.0, 0.74)),
        ]
        parts = [
            Part(Capsule((-0.50, 0.0, TORSO_Z), (0.48, 0.0, TORSO_Z), 0.18, 0.18), 0, 0.0),
            Part(Capsule((0.40, 0.0, 0.66), (0.70, 0.0, 0.92), 0.10, 0.075), 1, 0.07, 1),
            Part(Ellipsoid((0.80, 0.0, 0.96), (0.15, 0.095, 0.095)), 2, 0.05, 1),
            Part(Capsule((0.86, 0.0, 0.93), (0.99, 0.0, 0.89), 0.06, 0.045), 2, 0.03, 1),
            # ears: the left one a little longer, so left and right can be told apart
            Part(Capsule((0.76, 0.05, 1.02), (0.73, 0.075, 1.14), 0.03, 0.022), 2, 0.02, 1),
            Part(Capsule((0.76, -0.05, 1.02), (0.74, -0.07, 1.10), 0.03, 0.022), 2, 0.02, 1),
            Part(Capsule((-0.50, 0.0, 0.67), (-0.80, 0.0, 0.74), 0.05, 0.04), 3, 0.05, 2),
            Part(Capsule((-0.80, 0.0, 0.74), (-1.02, 0.0, 0.70), 0.04, 0.032), 4, 0.02, 2),
        ]
        instances, axes, names = [], [], []
        for leg, (x, y) in HIPS.items():
            up = len(bones)
            bones.append(Bone(f"{leg}_upper", 0, (x, y, HIP_Z)))
            bones.append(Bone(f"{leg}_lower", up, (x, y, KNEE_Z)))
            parts += _leg_parts(x, y, up, up + 1, chain=3 + len(instances))
            instances.append((np.array([x, y, HIP_Z]), np.eye(3)))
            axes.append(np.array([0.0, 0.0, -1.0]))
            names.append(leg)
        super().__init__(
            name="Creature",
            model=Model(parts, len(bones), weight_temperature=0.03, name="creature"),
            skeleton=Skeleton(tuple(bones)),
            spacing_small=0.038,
            instances=instances,
            instance_axis=axes,
            instance_cut=0.13,  # below HIP_Z - 0.13 = 0.36: the legs are identical below it
            instance_names=names,
        )

    def sample_pose(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(local (B,3,3), global_rot (3,3), global_shift (3,))``: moderate joint angles."""
        sk = self.skeleton
        local = np.tile(np.eye(3), (sk.n_bones, 1, 1))
        deg = np.pi / 180.0
        u = lambda a, b: rng.uniform(a, b) * deg  # noqa: E731
        local[sk.index("neck")] = rotation((0, 0, 1), u(-25, 25)) @ rotation((0, 1, 0), u(-20, 15))
        local[sk.index("head")] = rotation((0, 1, 0), u(-20, 20)) @ rotation((1, 0, 0), u(-15, 15))
        local[sk.index("tail")] = rotation((0, 0, 1), u(-30, 30)) @ rotation((0, 1, 0), u(-25, 15))
        local[sk.index("tail_tip")] = rotation((0, 0, 1), u(-30, 30))
        for leg in HIPS:
            local[sk.index(f"{leg}_upper")] = rotation((0, 1, 0), u(-25, 25)) @ rotation((1, 0, 0), u(-6, 6))
            local[sk.index(f"{leg}_lower")] = rotation((0, 1, 0), u(-5, 35))
        g = rotation((0, 0, 1), rng.uniform(0, 2 * np.pi))
        shift = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), 0.0])
        return local, g, shift


# --------------------------------------------------------------------------------- hand
FINGER_BASES = {
    "index": (-0.165, 0.2, 8.0),
    "middle": (-0.055, 0.21, 3.0),
    "ring": (0.055, 0.205, -3.0),
    "little": (0.165, 0.19, -8.0),
}
PHALANX = (0.17, 0.11, 0.085)
FINGER_R = (0.043, 0.038, 0.034, 0.03)


def _chain(
    base: np.ndarray, direction: np.ndarray, lengths, radii, first_bone: int, blend_first: float, chain: int
) -> tuple[list[Part], list[np.ndarray]]:
    parts, joints = [], []
    p = base
    for i, length in enumerate(lengths):
        q = p + length * direction
        parts.append(
            Part(
                Capsule(tuple(p), tuple(q), radii[i], radii[i + 1]),
                first_bone + i,
                blend_first if i == 0 else 0.015,
                chain,
            )
        )
        joints.append(p)
        p = q
    return parts, joints


class Hand(Body):
    def __init__(self) -> None:
        bones = [Bone("palm", -1, (0.0, 0.0, 0.0))]
        parts = [
            Part(RoundBox((0.0, 0.02, 0.0), (0.17, 0.16, 0.02), 0.04), 0, 0.0),
            Part(Capsule((0.0, -0.12, 0.0), (0.0, -0.36, 0.0), 0.11, 0.095), 0, 0.06, 1),
        ]
        instances, axes, names = [], [], []
        self.flex_axes: dict[str, np.ndarray] = {}
        for finger, (x, y, splay) in FINGER_BASES.items():
            rot = rotation((0, 0, 1), np.deg2rad(splay))
            direction = rot @ np.array([0.0, 1.0, 0.0])
            base = np.array([x, y, 0.0])
            first = len(bones)
            chain, joints = _chain(base, direction, PHALANX, FINGER_R, first, 0.035, chain=2 + len(instances))
            for i, j in enumerate(joints):
                bones.append(Bone(f"{finger}_{i}", 0 if i == 0 else first + i - 1, tuple(j)))
            parts += chain
            instances.append((base, rot))
            axes.append(direction)
            names.append(finger)
            self.flex_axes[finger] = rot @ np.array([1.0, 0.0, 0.0])
        t_dir = np.array([-0.75, 0.66, 0.0])
        t_dir /= np.linalg.norm(t_dir)
        first = len(bones)
        chain, joints = _chain(
            np.array([-0.17, -0.06, 0.0]), t_dir, (0.13, 0.1, 0.08), (0.05, 0.045, 0.04, 0.034), first, 0.05, chain=9
        )
        for i, j in enumerate(joints):
            bones.append(Bone(f"thumb_{i}", 0 if i == 0 else first + i - 1, tuple(j)))
        parts += chain
        self.flex_axes["thumb"] = np.cross(t_dir, [0.0, 0.0, 1.0])
        super().__init__(
            name="Hand",
            model=Model(parts, len(bones), weight_temperature=0.02, name="hand"),
            skeleton=Skeleton(tuple(bones)),
            spacing_small=0.021,
            instances=instances,
            instance_axis=axes,
            instance_cut=0.06,  # past the palm's blend
            instance_names=names,
        )

    def sample_pose(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sk = self.skeleton
        local = np.tile(np.eye(3), (sk.n_bones, 1, 1))
        deg = np.pi / 180.0
        for finger in list(FINGER_BASES) + ["thumb"]:
            ax = self.flex_axes[finger]
            ranges = ((-10, 35), (0, 40), (0, 30)) if finger != "thumb" else ((-10, 25), (0, 30), (0, 25))
            for i, (lo, hi) in enumerate(ranges):
                r = rotation(ax, rng.uniform(lo, hi) * deg)
                if i == 0:
                    r = rotation((0, 0, 1), rng.uniform(-4, 4) * deg) @ r
                local[sk.index(f"{finger}_{i}")] = r
        g = rotation((0, 0, 1), rng.uniform(0, 2 * np.pi)) @ rotation((1, 0, 0), rng.uniform(-0.4, 0.4))
        shift = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.0])
        return local, g, shift


BODIES = {"creature": Creature, "hand": Hand}
