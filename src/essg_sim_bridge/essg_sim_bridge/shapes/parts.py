"""The shape builder's toolkit: ``Parts`` (a triangle soup of primitives), ``Context`` and shared helpers.

Every builder has the signature of ``Builder``: ``(p, F, L, U, ctx)``. It adds primitives to
``p: Parts`` in the object's own frame: x forward (the object's front), y left, z up, the box
centred at the origin. ``F``, ``L`` and ``U`` are the box's full extents in metres (floats,
at least 1 mm) along forward, left and up, so the box spans [-F/2, F/2] x [-L/2, L/2] x
[-U/2, U/2]; builders stay inside it. ``ctx: Context`` gives the scene, the object, its
frame and the instance's seeded generator. Every part carries a material slot (0 main,
1 secondary, 2 detail) that ``appearance`` colours per instance.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from essg_sim_bridge.errors import EssgSimBridgeError
from essg_sim_bridge.scenes import Scene, SceneObject

SEGMENTS = 12  # around a revolved primitive


class ShapeError(EssgSimBridgeError):
    """A shape could not be built for an object."""


@dataclass
class Parts:
    """A triangle soup in an object's local frame, with a material slot per triangle."""

    vertices: list[np.ndarray] = field(default_factory=list)
    triangles: list[np.ndarray] = field(default_factory=list)
    slots: list[np.ndarray] = field(default_factory=list)
    count: int = 0

    def add(self, v: np.ndarray, f: np.ndarray, slot: int) -> None:
        """Append vertices ``v`` (K, 3) and triangles ``f`` (indices into ``v``), all in material ``slot``."""
        self.vertices.append(np.asarray(v, float))
        self.triangles.append(np.asarray(f, np.int64) + self.count)
        self.slots.append(np.full(len(f), slot, np.uint8))
        self.count += len(v)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(vertices (N, 3), triangles (M, 3), slots (M,)) of everything added, in order."""
        if not self.vertices:
            return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.uint8)
        return np.concatenate(self.vertices), np.concatenate(self.triangles), np.concatenate(self.slots)

    # primitives -----------------------------------------------------------------------------------
    def box(self, x0: float, x1: float, y0: float, y1: float, z0: float, z1: float, slot: int = 0) -> None:
        """An axis-aligned box [x0, x1] x [y0, y1] x [z0, z1] (empty sizes are skipped)."""
        x0, x1, y0, y1, z0, z1 = (float(v) for v in (x0, x1, y0, y1, z0, z1))
        if x1 - x0 <= 1e-5 or y1 - y0 <= 1e-5 or z1 - z0 <= 1e-5:
            return
        v = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
        f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
        self.add(v, f, slot)

    def cbox(self, cx: float, cy: float, cz: float, sx: float, sy: float, sz: float, slot: int = 0) -> None:
        """A box by centre and full sizes."""
        self.box(cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2, cz - sz / 2, cz + sz / 2, slot)

    def lathe(self, profile: Sequence[tuple[float, float]], cx: float = 0.0, cy: float = 0.0, rx: float = 1.0,
              ry: float = 1.0, slot: int = 0, n: int = SEGMENTS, axis: int = 2, z0: float = 0.0) -> None:
        """A revolved surface of ``profile`` [(radius fraction, height), ...] around an axis.

        Radii scale by ``rx``, ``ry`` (an elliptical section); heights are offsets from ``z0``
        along ``axis`` (2 = z; 0 or 1 lays the solid along x or y, centred at (cx, cy) across).
        """
        prof = np.asarray(profile, float)
        ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
        ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        m = len(prof)
        v = np.zeros((m * n, 3))
        for i, (r, h) in enumerate(prof):
            a = ring[:, 0] * r * rx
            b = ring[:, 1] * r * ry
            v[i * n:(i + 1) * n] = np.stack([a, b, np.full(n, z0 + h)], axis=1)
        faces = []
        for i in range(m - 1):
            for j in range(n):
                a, b = i * n + j, i * n + (j + 1) % n
                c, d = a + n, b + n
                faces += [[a, b, d], [a, d, c]]
        v = _to_axis(v, axis, cx, cy)
        self.add(v, np.array(faces), slot)

    def cyl(self, cx: float, cy: float, z0: float, z1: float, rx: float, ry: float | None = None, slot: int = 0,
            axis: int = 2, n: int = SEGMENTS) -> None:
        """A closed (elliptical) cylinder from z0 to z1 along ``axis``."""
        if z1 - z0 <= 1e-5 or rx <= 1e-5:
            return
        h = z1 - z0
        self.lathe([(0, 0), (1, 0), (1, h), (0, h)], cx, cy, rx, ry if ry is not None else rx, slot, n, axis, z0)

    def frustum(self, cx: float, cy: float, z0: float, z1: float, r0: float, r1: float, slot: int = 0,
                axis: int = 2, sy: float = 1.0, n: int = SEGMENTS) -> None:
        """A closed truncated cone from z0 (radius r0) to z1 (radius r1) along ``axis``, ``sy`` times as wide in y."""
        if z1 - z0 <= 1e-5:
            return
        h = z1 - z0
        self.lathe([(0, 0), (r0, 0), (r1, h), (0, h)], cx, cy, 1.0, sy, slot, n, axis, z0)

    def ellipsoid(self, cx: float, cy: float, cz: float, rx: float, ry: float, rz: float, slot: int = 0,
                  n: int = 10) -> None:
        """An ellipsoid centred at (cx, cy, cz) with semi-axes rx, ry, rz (``n`` segments around)."""
        if min(rx, ry, rz) <= 1e-5:
            return
        lat = np.linspace(-np.pi / 2, np.pi / 2, max(4, n // 2 + 1))
        prof = [(math.cos(t), math.sin(t)) for t in lat]
        self.lathe([(r, rz * h) for r, h in prof], cx, cy, rx, ry, slot, n, 2, cz)


def _to_axis(v: np.ndarray, axis: int, cx: float, cy: float) -> np.ndarray:
    """Move a solid built along z (around (0, 0)) to lie along ``axis`` centred at (cx, cy) across."""
    if axis == 2:
        return v + np.array([cx, cy, 0.0])
    a, b, h = v[:, 0], v[:, 1], v[:, 2]
    if axis == 0:  # along x; (cx, cy) are the y, z of the axis
        return np.stack([h, a + cx, b + cy], axis=1)
    return np.stack([a + cx, h, b + cy], axis=1)  # along y; (cx, cy) are x, z


# context ------------------------------------------------------------------------------------------
@dataclass
class Context:
    """What a builder may know beyond its box: the scene, the object, its frame, a seeded generator."""

    scene: Scene
    obj: SceneObject
    rng: np.random.Generator
    center: np.ndarray
    rotation: np.ndarray   # columns: the builder's forward, left, up axes in map

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Map points (..., 3) in the builder's frame: forward, left, up from the box centre."""
        return (np.asarray(points, float) - self.center) @ self.rotation

    def children(self, labels: set[str] | None = None) -> list[SceneObject]:
        """Objects whose box centre lies inside this object's box (its parts and contents)."""
        lo, hi = self.obj.box.min - 0.01, self.obj.box.max + 0.01
        return [o for o in self.scene.objects if o is not self.obj and (labels is None or o.label in labels)
                and np.all(np.asarray(o.box.center) >= lo) and np.all(np.asarray(o.box.center) <= hi)]


Builder = Callable[[Parts, float, float, float, Context], None]
"""A shape builder: ``(p, F, L, U, ctx)`` adds an object's parts to ``p``."""


def _clamp(v: float, lo: float, hi: float) -> float:
    """``v`` limited to [lo, hi]."""
    return max(lo, min(hi, v))


def _long_axis(F: float, L: float) -> int:
    """The longer horizontal side: 0 (forward) or 1 (left)."""
    return 0 if F >= L else 1


def _along(p: Parts, axis: int, a0: float, a1: float, w0: float, w1: float, z0: float, z1: float,
           slot: int) -> None:
    """A box spanning [a0, a1] along the horizontal ``axis`` and [w0, w1] across it."""
    if axis == 0:
        p.box(a0, a1, w0, w1, z0, z1, slot)
    else:
        p.box(w0, w1, a0, a1, z0, z1, slot)


def _open_vessel(p: Parts, F: float, L: float, U: float, base: float, wall: float, slot: int = 0, cx: float = 0.0,
                 cy: float = 0.0, rx: float | None = None, ry: float | None = None) -> None:
    """An open revolved shell: base radius ``base`` (fraction), walls ``wall`` thick (fraction)."""
    b = -U / 2
    rx = F / 2 if rx is None else rx
    ry = L / 2 if ry is None else ry
    w = max(wall, 0.04)
    prof = [(0, 0), (base, 0), (1.0, U), (1.0 - w, U), (max(base - w, 0.0), U * min(0.12, 0.5)), (0, U * 0.12)]
    p.lathe(prof, cx, cy, rx, ry, slot, z0=b)
