"""Recognisable object shapes made of simple primitives inside each object's box.

Every builder draws in the object's own frame: x forward (the object's front), y left, z up,
the box centred at the origin with full sizes ``F`` (forward), ``L`` (left) and ``U`` (up).
Parts carry a material slot (0 main, 1 secondary, 2 detail) that ``appearance`` colours per
instance. A table is a top on legs, a chair a seat, legs and a back, a fridge a tall box with
two doors and handles, a bowl an open revolved shell, and so on; labels without a builder
get a rounded box. Everything stays inside the metadata box, so ground-truth boxes and
rendered pixels agree. Per-instance variations (leg styles, drawer counts) are drawn from
the instance's seeded generator: deterministic.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from essg_sim_bridge.scenes import Scene, SceneObject

SEGMENTS = 12  # around a revolved primitive


class ShapeError(Exception):
    """A shape could not be built for an object."""


@dataclass
class Parts:
    """A triangle soup in an object's local frame, with a material slot per triangle."""

    vertices: list[np.ndarray] = field(default_factory=list)
    triangles: list[np.ndarray] = field(default_factory=list)
    slots: list[np.ndarray] = field(default_factory=list)
    count: int = 0

    def add(self, v: np.ndarray, f: np.ndarray, slot: int) -> None:
        self.vertices.append(np.asarray(v, float))
        self.triangles.append(np.asarray(f, np.int64) + self.count)
        self.slots.append(np.full(len(f), slot, np.uint8))
        self.count += len(v)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self.vertices:
            return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.uint8)
        return np.concatenate(self.vertices), np.concatenate(self.triangles), np.concatenate(self.slots)

    # primitives -----------------------------------------------------------------------------------
    def box(self, x0, x1, y0, y1, z0, z1, slot: int = 0) -> None:
        """An axis-aligned box [x0, x1] x [y0, y1] x [z0, z1] (empty sizes are skipped)."""
        x0, x1, y0, y1, z0, z1 = (float(v) for v in (x0, x1, y0, y1, z0, z1))
        if x1 - x0 <= 1e-5 or y1 - y0 <= 1e-5 or z1 - z0 <= 1e-5:
            return
        v = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
        f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
        self.add(v, f, slot)

    def cbox(self, cx, cy, cz, sx, sy, sz, slot: int = 0) -> None:
        """A box by centre and full sizes."""
        self.box(cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2, cz - sz / 2, cz + sz / 2, slot)

    def lathe(self, profile, cx=0.0, cy=0.0, rx=1.0, ry=1.0, slot: int = 0, n: int = SEGMENTS,
              axis: int = 2, z0: float = 0.0) -> None:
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

    def cyl(self, cx, cy, z0, z1, rx, ry=None, slot: int = 0, axis: int = 2, n: int = SEGMENTS) -> None:
        """A closed (elliptical) cylinder from z0 to z1 along ``axis``."""
        if z1 - z0 <= 1e-5 or rx <= 1e-5:
            return
        h = z1 - z0
        self.lathe([(0, 0), (1, 0), (1, h), (0, h)], cx, cy, rx, ry if ry is not None else rx, slot, n, axis, z0)

    def frustum(self, cx, cy, z0, z1, r0, r1, slot: int = 0, axis: int = 2, sy: float = 1.0,
                n: int = SEGMENTS) -> None:
        if z1 - z0 <= 1e-5:
            return
        h = z1 - z0
        self.lathe([(0, 0), (r0, 0), (r1, h), (0, h)], cx, cy, 1.0, sy, slot, n, axis, z0)

    def ellipsoid(self, cx, cy, cz, rx, ry, rz, slot: int = 0, n: int = 10) -> None:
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
        return (np.asarray(points, float) - self.center) @ self.rotation

    def children(self, labels: set[str] | None = None) -> list[SceneObject]:
        """Objects whose box centre lies inside this object's box (its parts and contents)."""
        lo, hi = self.obj.box.min - 0.01, self.obj.box.max + 0.01
        return [o for o in self.scene.objects if o is not self.obj and (labels is None or o.label in labels)
                and np.all(np.asarray(o.box.center) >= lo) and np.all(np.asarray(o.box.center) <= hi)]


Builder = Callable[[Parts, float, float, float, Context], None]


def _clamp(v, lo, hi):
    return max(lo, min(hi, v))


def _long_axis(F: float, L: float) -> int:
    return 0 if F >= L else 1


def _along(p: Parts, axis: int, a0, a1, w0, w1, z0, z1, slot: int) -> None:
    """A box spanning [a0, a1] along the horizontal ``axis`` and [w0, w1] across it."""
    if axis == 0:
        p.box(a0, a1, w0, w1, z0, z1, slot)
    else:
        p.box(w0, w1, a0, a1, z0, z1, slot)


# furniture ----------------------------------------------------------------------------------------
def table(p: Parts, F, L, U, ctx: Context, *, shelf: bool = False, round_ok: bool = True) -> None:
    b, t = -U / 2, U / 2
    th = _clamp(0.07 * U, 0.02, 0.06)
    lw = _clamp(0.07 * min(F, L), 0.03, 0.08)
    style = int(ctx.rng.integers(3))
    if round_ok and abs(F - L) < 0.08 * max(F, L) and style == 2:
        p.cyl(0, 0, t - th, t, F / 2, L / 2, 0, n=20)
        p.cyl(0, 0, b + th, t - th, lw, lw, 1)
        p.cyl(0, 0, b, b + th, 0.3 * F, 0.3 * L, 1)
        return
    p.box(-F / 2, F / 2, -L / 2, L / 2, t - th, t, 0)
    ins = _clamp(0.04 * min(F, L), 0.01, 0.06)
    if style == 1 and U > 0.3:  # panel ends on the short sides
        ax = _long_axis(F, L)
        long, short = (F, L) if ax == 0 else (L, F)
        for s in (-1, 1):
            c = s * (long / 2 - ins - lw / 2)
            _along(p, ax, c - lw / 2, c + lw / 2, -short / 2 + ins, short / 2 - ins, b, t - th, 1)
        _along(p, ax, -long / 2 + ins, long / 2 - ins, -lw / 4, lw / 4, b + 0.1 * U, b + 0.1 * U + lw, 1)
    else:
        for sx in (-1, 1):
            for sy in (-1, 1):
                cx, cy = sx * (F / 2 - ins - lw / 2), sy * (L / 2 - ins - lw / 2)
                p.cbox(cx, cy, (b + t - th) / 2, lw, lw, U - th, 1 if style else 0)
    if shelf and U > 0.3:
        p.box(-F / 2 + ins, F / 2 - ins, -L / 2 + ins, L / 2 - ins, b + 0.18 * U, b + 0.18 * U + th * 0.7, 1)


def desk(p: Parts, F, L, U, ctx: Context) -> None:
    from essg_sim_bridge.layout import counter_pieces
    pieces = counter_pieces(ctx.scene, ctx.obj)
    if len(pieces) > 1:  # an L-shaped corner desk: a top on panels over each piece
        for piece in pieces:
            corners = ctx.to_local(piece.corners())
            a, c = corners.min(axis=0), corners.max(axis=0)
            p.box(a[0], c[0], a[1], c[1], c[2] - 0.04, c[2], 0)
            p.box(a[0] + 0.03, c[0] - 0.03, a[1] + 0.03, c[1] - 0.03, a[2], c[2] - 0.04, 1)
        return
    b, t = -U / 2, U / 2
    th = _clamp(0.05 * U, 0.02, 0.05)
    p.box(-F / 2, F / 2, -L / 2, L / 2, t - th, t, 0)
    pw = _clamp(0.3 * L, 0.25, 0.5)
    side = 1 if ctx.rng.random() < 0.5 else -1
    y0, y1 = sorted((side * (L / 2 - pw), side * L / 2))
    p.box(-F / 2 + 0.02, F / 2 - 0.02, y0, y1, b, t - th, 0)
    n = max(1, int(round((U - th) / 0.22)))
    h = (U - th) / n
    for i in range(n):
        p.box(F / 2 - 0.02, F / 2, y0 + 0.02, y1 - 0.02, b + i * h + 0.015, b + (i + 1) * h - 0.015, 1)
        p.cbox(F / 2 - 0.005, (y0 + y1) / 2, b + (i + 0.5) * h, 0.01, 0.1, 0.02, 2)
    oy0, oy1 = sorted((-side * (L / 2 - 0.04), -side * L / 2))
    p.box(-F / 2 + 0.02, F / 2 - 0.02, oy0, oy1, b, t - th, 0)
    p.box(-F / 2 + 0.01, -F / 2 + 0.03, -L / 2 + 0.05, L / 2 - 0.05, b + 0.35 * U, t - th, 1)


def side_table(p: Parts, F, L, U, ctx: Context) -> None:
    if ctx.rng.random() < 0.5:
        table(p, F, L, U, ctx, shelf=True)
        return
    b, t = -U / 2, U / 2
    leg = _clamp(0.12 * U, 0.03, 0.1)
    p.box(-F / 2, F / 2, -L / 2, L / 2, t - 0.03, t, 0)
    p.box(-F / 2 + 0.02, F / 2 - 0.01, -L / 2 + 0.02, L / 2 - 0.02, b + leg, t - 0.03, 0)
    for sx in (-1, 1):
        for sy in (-1, 1):
            p.cbox(sx * (F / 2 - 0.04), sy * (L / 2 - 0.04), b + leg / 2, 0.04, 0.04, leg, 2)
    p.box(F / 2 - 0.012, F / 2, -L / 2 + 0.04, L / 2 - 0.04, t - 0.03 - 0.3 * (U - leg), t - 0.05, 1)
    p.cbox(F / 2 - 0.004, 0, t - 0.04 - 0.15 * (U - leg), 0.008, 0.08, 0.02, 2)


def chair(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    seat = b + _clamp(0.48 * U, 0.35, 0.55)
    st = 0.05
    lw = _clamp(0.08 * min(F, L), 0.025, 0.05)
    p.box(-F / 2, F / 2, -L / 2, L / 2, seat - st, seat, 0)
    p.box(-F / 2 + 0.03, F / 2 - 0.03, -L / 2 + 0.03, L / 2 - 0.03, seat, seat + 0.025, 1)
    for sx in (-1, 1):
        for sy in (-1, 1):
            p.cbox(sx * (F / 2 - lw), sy * (L / 2 - lw), (b + seat - st) / 2, lw, lw, seat - st - b, 0)
    bt = 0.045
    if ctx.rng.random() < 0.5:  # solid back
        p.box(-F / 2, -F / 2 + bt, -L / 2 + 0.01, L / 2 - 0.01, seat, t, 0)
    else:  # posts and rails
        for sy in (-1, 1):
            p.box(-F / 2, -F / 2 + bt, sy * (L / 2 - lw) - lw / 2, sy * (L / 2 - lw) + lw / 2, seat, t, 0)
        for k in range(3):
            z = t - 0.02 - k * 0.12
            if z - 0.05 > seat:
                p.box(-F / 2, -F / 2 + bt * 0.7, -L / 2 + lw, L / 2 - lw, z - 0.05, z, 0)


def stool(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.cyl(0, 0, t - 0.05, t, F / 2, L / 2, 1, n=16)
    lw = _clamp(0.08 * min(F, L), 0.02, 0.04)
    for k in range(4):
        a = math.pi / 4 + k * math.pi / 2
        cx, cy = 0.33 * F * math.cos(a), 0.33 * L * math.sin(a)
        p.cbox(cx, cy, (b + t - 0.05) / 2, lw, lw, U - 0.05, 0)
    p.box(-0.3 * F, 0.3 * F, -lw / 2, lw / 2, b + 0.3 * U, b + 0.3 * U + lw, 0)
    p.box(-lw / 2, lw / 2, -0.3 * L, 0.3 * L, b + 0.3 * U, b + 0.3 * U + lw, 0)


def upholstered(p: Parts, F, L, U, ctx: Context, *, cushions: int = 1) -> None:
    """An armchair or sofa: base, seat cushions, back and arms."""
    b, t = -U / 2, U / 2
    leg = _clamp(0.08 * U, 0.03, 0.1)
    seat = b + _clamp(0.45 * U, 0.3, 0.5)
    arm = _clamp(0.12 * L, 0.08, 0.22)
    back = _clamp(0.22 * F, 0.12, 0.3)
    p.box(-F / 2, F / 2, -L / 2, L / 2, b + leg, seat - 0.1, 0)
    for sx in (-1, 1):
        for sy in (-1, 1):
            p.cbox(sx * (F / 2 - 0.05), sy * (L / 2 - 0.05), b + leg / 2, 0.05, 0.05, leg, 2)
    width = (L - 2 * arm) / cushions
    for k in range(cushions):
        y0 = -L / 2 + arm + k * width
        p.box(-F / 2 + back, F / 2 - 0.01, y0 + 0.005, y0 + width - 0.005, seat - 0.1, seat, 1)
    p.box(-F / 2, -F / 2 + back, -L / 2 + arm, L / 2 - arm, seat - 0.1, t, 0)
    armtop = min(t, seat + _clamp(0.25 * U, 0.15, 0.3))
    for sy in (-1, 1):
        y0, y1 = sorted((sy * L / 2, sy * (L / 2 - arm)))
        p.box(-F / 2, F / 2, y0, y1, seat - 0.1, armtop, 0)


def armchair(p, F, L, U, ctx):
    upholstered(p, F, L, U, ctx, cushions=1)


def sofa(p, F, L, U, ctx):
    upholstered(p, F, L, U, ctx, cushions=max(1, min(4, int(round(L / 0.7)))))


def ottoman(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    leg = _clamp(0.15 * U, 0.02, 0.08)
    if ctx.rng.random() < 0.4:
        p.cyl(0, 0, b, t - 0.04, F / 2 * 0.97, L / 2 * 0.97, 0, n=16)
        p.cyl(0, 0, t - 0.04, t, F / 2, L / 2, 1, n=16)
        return
    p.box(-F / 2, F / 2, -L / 2, L / 2, b + leg, t - 0.05, 0)
    p.box(-F / 2 + 0.01, F / 2 - 0.01, -L / 2 + 0.01, L / 2 - 0.01, t - 0.05, t, 1)
    for sx in (-1, 1):
        for sy in (-1, 1):
            p.cbox(sx * (F / 2 - 0.04), sy * (L / 2 - 0.04), b + leg / 2, 0.04, 0.04, leg, 2)


def bed(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    frame = b + _clamp(0.3 * U, 0.2, 0.35)
    mattress = min(t, frame + 0.22)
    head = _clamp(0.05 * F, 0.05, 0.1)
    p.box(-F / 2 + head, F / 2, -L / 2, L / 2, b + 0.05, frame, 0)
    for sx in (-1, 1):
        for sy in (-1, 1):
            p.cbox(sx * (F / 2 - 0.04), sy * (L / 2 - 0.04), b + 0.025, 0.06, 0.06, 0.05, 0)
    p.box(-F / 2 + head, F / 2 - 0.02, -L / 2 + 0.02, L / 2 - 0.02, frame, mattress - 0.03, 1)
    p.box(-F / 2 + head + 0.35 * F, F / 2 - 0.01, -L / 2 + 0.01, L / 2 - 0.01, mattress - 0.05, mattress, 2)
    p.box(-F / 2, -F / 2 + head, -L / 2, L / 2, b, t, 0)
    if ctx.rng.random() < 0.4:
        p.box(F / 2 - 0.04, F / 2, -L / 2, L / 2, b, min(t, mattress - 0.05), 0)


def dog_bed(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = _clamp(0.15 * min(F, L), 0.05, 0.15)
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.4 * U, 1)
    for sx in (-1, 1):
        p.box(sx * F / 2 - (r if sx > 0 else 0), sx * F / 2 + (0 if sx > 0 else r), -L / 2, L / 2, b, t, 0)
        p.box(-F / 2 + r, F / 2 - r, sx * L / 2 - (r if sx > 0 else 0), sx * L / 2 + (0 if sx > 0 else r), b, t, 0)


def cabinet(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    door = _clamp(0.08 * F, 0.005, 0.02)
    p.box(-F / 2, F / 2 - door, -L / 2, L / 2, b, t, 1)
    doors = 2 if L > 0.6 else 1
    w = L / doors
    high = ctx.obj.box.center[2] - ctx.scene.floor_z > 1.3  # wall cabinet: handles at the bottom
    for k in range(doors):
        y0 = -L / 2 + k * w
        p.box(F / 2 - door, F / 2, y0 + 0.008, y0 + w - 0.008, b + 0.008, t - 0.008, 0)
        hy = y0 + (0.15 * w if (k == 1 or doors == 1 and ctx.rng.random() < 0.5) else 0.85 * w)
        hz = b + 0.15 * U if high else t - 0.15 * U
        p.cbox(F / 2 + 0.0, hy, hz, min(0.015, F * 0.5), 0.015, min(0.12, 0.3 * U), 2)


def drawer(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    front = _clamp(0.06 * F, 0.005, 0.02)
    p.box(-F / 2, F / 2 - front, -L / 2, L / 2, b, t, 1)
    p.box(F / 2 - front, F / 2, -L / 2 + 0.006, L / 2 - 0.006, b + 0.006, t - 0.006, 0)
    p.cbox(F / 2, 0, 0.0, min(0.015, F * 0.4), min(0.16, 0.4 * L), min(0.02, 0.3 * U), 2)


def dresser(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    leg = _clamp(0.08 * U, 0.02, 0.1)
    p.box(-F / 2, F / 2 - 0.02, -L / 2 + 0.01, L / 2 - 0.01, b + leg, t - 0.03, 1)
    p.box(-F / 2, F / 2, -L / 2, L / 2, t - 0.03, t, 0)
    for sx in (-1, 1):
        for sy in (-1, 1):
            p.cbox(sx * (F / 2 - 0.04), sy * (L / 2 - 0.04), b + leg / 2, 0.04, 0.04, leg, 0)
    rows = int(_clamp(round((U - leg) / 0.25), 2, 6))
    cols = 2 if L > 1.0 else 1
    h, w = (U - leg - 0.03) / rows, (L - 0.02) / cols
    for i in range(rows):
        for j in range(cols):
            z0, y0 = b + leg + i * h, -L / 2 + 0.01 + j * w
            p.box(F / 2 - 0.02, F / 2, y0 + 0.01, y0 + w - 0.01, z0 + 0.01, z0 + h - 0.01, 0)
            p.cbox(F / 2, y0 + w / 2, z0 + h / 2, 0.012, 0.1, 0.018, 2)


def tv_stand(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    th = 0.03
    p.box(-F / 2, F / 2, -L / 2, L / 2, t - th, t, 0)
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + th, 0)
    for sy in (-1, 1):
        p.box(-F / 2, F / 2, sy * L / 2 - th / 2 - sy * th / 2, sy * L / 2 + th / 2 - sy * th / 2, b, t, 0)
    p.box(-F / 2, -F / 2 + 0.01, -L / 2, L / 2, b, t, 1)
    p.box(-F / 2, F / 2 - 0.02, -L / 2, L / 2, b + U / 2 - th / 2, b + U / 2 + th / 2, 0)
    p.box(-F / 2, F / 2 - 0.02, -th / 2, th / 2, b, t, 0)


def shelving_unit(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    th = 0.03
    for sy in (-1, 1):
        lo = sy * L / 2 - (th if sy > 0 else 0)
        p.box(-F / 2, F / 2, lo, lo + th, b, t, 0)
    p.box(-F / 2, -F / 2 + 0.01, -L / 2 + th, L / 2 - th, b, t, 1)
    p.box(-F / 2, F / 2, -L / 2 + th, L / 2 - th, t - th, t, 0)
    if not ctx.children({'Shelf'}):  # the unit's Shelf objects draw the boards themselves
        n = max(2, int(round(U / 0.4)))
        for k in range(n):
            z = b + k * (U - th) / n
            p.box(-F / 2 + 0.01, F / 2, -L / 2 + th, L / 2 - th, z, z + th, 0)


def shelf(p: Parts, F, L, U, ctx: Context) -> None:
    th = min(U, 0.03)
    p.box(-F / 2, F / 2, -L / 2, L / 2, -U / 2, -U / 2 + th, 0)


def counter_top(p: Parts, F, L, U, ctx: Context) -> None:
    from essg_sim_bridge.layout import counter_pieces
    for piece in counter_pieces(ctx.scene, ctx.obj, holes=True):
        lo, hi = piece.corners().min(axis=0), piece.corners().max(axis=0)
        corners = ctx.to_local(np.array([lo, hi]))
        a, c = corners.min(axis=0), corners.max(axis=0)
        if U > 0.15:  # the metadata box holds the counter's body too
            p.box(a[0] + 0.02, c[0] - 0.02, a[1] + 0.02, c[1] - 0.02, a[2], c[2] - 0.04, 1)
            p.box(a[0], c[0], a[1], c[1], c[2] - 0.04, c[2], 0)
        else:
            p.box(a[0], c[0], a[1], c[1], a[2], c[2], 0)


def fridge(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2 - 0.04, -L / 2, L / 2, b, t, 1)
    split = b + 0.62 * U
    p.box(F / 2 - 0.04, F / 2 - 0.005, -L / 2 + 0.005, L / 2 - 0.005, b + 0.005, split - 0.008, 0)
    p.box(F / 2 - 0.04, F / 2 - 0.005, -L / 2 + 0.005, L / 2 - 0.005, split + 0.008, t - 0.005, 0)
    hy = L / 2 - 0.08 if ctx.rng.random() < 0.5 else -L / 2 + 0.08
    p.box(F / 2 - 0.005, F / 2, hy - 0.012, hy + 0.012, split - 0.35, split - 0.05, 2)
    p.box(F / 2 - 0.005, F / 2, hy - 0.012, hy + 0.012, split + 0.05, split + 0.25, 2)


def microwave(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2 - 0.01, -L / 2, L / 2, b, t, 0)
    p.box(F / 2 - 0.01, F / 2, -L / 2 + 0.03, L / 2 * 0.3, b + 0.04, t - 0.04, 1)
    p.box(F / 2 - 0.01, F / 2, L / 2 * 0.4, L / 2 - 0.02, b + 0.04, t - 0.04, 2)
    p.cbox(F / 2, L / 2 * 0.33, 0, 0.01, 0.015, 0.5 * U, 0)


def toaster(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2 + 0.01, F / 2 - 0.01, -L / 2 + 0.01, L / 2 - 0.01, b, t - 0.01, 0)
    p.box(-F / 2 + 0.02, F / 2 - 0.02, -L / 2 + 0.015, L / 2 - 0.015, t - 0.01, t, 0)
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    for s in (-1, 1):
        _along(p, ax, -long / 2 + 0.03, long / 2 - 0.03, s * short * 0.18 - 0.012, s * short * 0.18 + 0.012,
               t - 0.002, t + 0.0, 1)
        _along(p, ax, -long / 2 + 0.03, long / 2 - 0.03, s * short * 0.18 - 0.012, s * short * 0.18 + 0.012,
               t - 0.004, t - 0.001, 1)
    p.cbox(F / 2 - 0.005, 0.0, b + 0.5 * U, 0.01, 0.03, 0.02, 2)


def coffee_machine(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.12 * U, 0)
    p.box(-F / 2, -F / 2 + 0.45 * F, -L / 2, L / 2, b, t, 0)
    p.box(-F / 2, F / 2, -L / 2, L / 2, t - 0.25 * U, t, 0)
    p.frustum(0.2 * F, 0, b + 0.12 * U, t - 0.3 * U, 0.22 * min(F, L), 0.16 * min(F, L), 1)
    p.cbox(F / 2 - 0.005, 0, t - 0.12 * U, 0.01, 0.3 * L, 0.05 * U, 2)


def screen(p: Parts, F, L, U, ctx: Context, *, stand_ok: bool = True) -> None:
    """A television or monitor: a thin panel with a dark screen on its front, on a stand if it is tall."""
    b, t = -U / 2, U / 2
    thick = _clamp(0.25 * F, 0.02, 0.07)
    stand = stand_ok and F > 0.15 and U > 0.25
    z0 = b + (0.15 * U if stand else 0.0)
    p.box(-thick / 2, thick / 2, -L / 2, L / 2, z0, t, 0)
    p.box(thick / 2, thick / 2 + 0.005, -L / 2 + 0.02, L / 2 - 0.02, z0 + 0.02, t - 0.02, 1)
    if stand:
        p.box(-0.4 * F, 0.4 * F, -0.15 * L, 0.15 * L, b, b + 0.02, 2)
        p.box(-0.02, 0.02, -0.04, 0.04, b + 0.02, z0, 2)


def television(p, F, L, U, ctx):
    screen(p, F, L, U, ctx)


def desktop(p, F, L, U, ctx):
    screen(p, F, L, U, ctx)


def laptop(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    base = min(0.02, 0.3 * U)
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + base, 0)
    if U < 0.06:  # closed
        p.box(-F / 2 + 0.002, F / 2 - 0.002, -L / 2 + 0.002, L / 2 - 0.002, b + base, t, 2)
        return
    p.box(-F / 2 + 0.04, F / 2 - 0.03, -L / 2 + 0.02, L / 2 - 0.02, b + base, b + base + 0.002, 1)
    p.box(-F / 2, -F / 2 + 0.012, -L / 2, L / 2, b + base, t, 0)
    p.box(-F / 2 + 0.012, -F / 2 + 0.015, -L / 2 + 0.015, L / 2 - 0.015, b + base + 0.015, t - 0.015, 1)


# kitchen and table ware ---------------------------------------------------------------------------
def _open_vessel(p: Parts, F, L, U, base: float, wall: float, slot: int = 0, cx: float = 0.0, cy: float = 0.0,
                 rx: float | None = None, ry: float | None = None) -> None:
    """An open revolved shell: base radius ``base`` (fraction), walls ``wall`` thick (fraction)."""
    b = -U / 2
    rx = F / 2 if rx is None else rx
    ry = L / 2 if ry is None else ry
    w = max(wall, 0.04)
    prof = [(0, 0), (base, 0), (1.0, U), (1.0 - w, U), (max(base - w, 0.0), U * min(0.12, 0.5)), (0, U * 0.12)]
    p.lathe(prof, cx, cy, rx, ry, slot, z0=b)


def bowl(p, F, L, U, ctx):
    _open_vessel(p, F, L, U, 0.45, 0.08)


def plate(p: Parts, F, L, U, ctx: Context) -> None:
    b = -U / 2
    p.lathe([(0, 0), (0.62, 0), (0.7, U * 0.35), (1.0, U), (0.96, U), (0.66, U * 0.5), (0, U * 0.5)], 0, 0, F / 2,
            L / 2, 0, n=16, z0=b)


def cup(p, F, L, U, ctx):
    _open_vessel(p, F, L, U, 0.72, 0.1)


def mug(p: Parts, F, L, U, ctx: Context) -> None:
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    r = min(short / 2, long / 2 * 0.8)
    c = -long / 2 + r
    cx, cy = (c, 0.0) if ax == 0 else (0.0, c)
    _open_vessel(p, F, L, U, 0.95, 0.1, 0, cx, cy, r, r)
    hx0, hx1 = c + r * 0.9, long / 2
    b, t = -U / 2, U / 2
    _along(p, ax, hx1 - 0.012, hx1, -0.01, 0.01, b + 0.2 * U, t - 0.2 * U, 0)
    _along(p, ax, hx0, hx1, -0.01, 0.01, t - 0.25 * U, t - 0.15 * U, 0)
    _along(p, ax, hx0, hx1, -0.01, 0.01, b + 0.15 * U, b + 0.25 * U, 0)


def pot(p: Parts, F, L, U, ctx: Context) -> None:
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    r = min(short / 2, long / 2 * 0.85)
    _open_vessel(p, F, L, U, 0.96, 0.06, 0, 0, 0, r, r)
    t = U / 2
    for s in (-1, 1):
        _along(p, ax, s * r if s > 0 else -long / 2, long / 2 if s > 0 else -r, -0.02, 0.02, t - 0.2 * U,
               t - 0.1 * U, 2)


def pan(p: Parts, F, L, U, ctx: Context) -> None:
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    r = min(short / 2, long / 2)
    c = -long / 2 + r
    cx, cy = (c, 0.0) if ax == 0 else (0.0, c)
    h = min(U, 0.06)
    b = -U / 2
    p.lathe([(0, 0), (0.85, 0), (1.0, h), (0.95, h), (0.8, 0.2 * h), (0, 0.2 * h)], cx, cy, r, r, 0, z0=b)
    _along(p, ax, c + r * 0.95, long / 2, -0.015, 0.015, b + h * 0.6, b + h * 0.6 + 0.02, 2)


def kettle(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = 0.38 * min(F, L)
    p.lathe([(0, 0), (0.9, 0), (1.0, 0.3 * U), (0.8, 0.65 * U), (0.35, 0.72 * U), (0, 0.72 * U)], 0, 0, r, r,
            0, z0=b)
    p.frustum(0, 0, b + 0.3 * U, b + 0.6 * U, 0.05, 0.02, 0, axis=0)  # spout, along x from the body
    p.box(r * 0.9, F / 2, -0.015, 0.015, b + 0.45 * U, b + 0.55 * U, 0)
    p.box(-r * 0.6, r * 0.6, -0.012, 0.012, t - 0.06, t, 1)
    for s in (-1, 1):
        p.box(s * r * 0.6 - 0.012, s * r * 0.6 + 0.012, -0.012, 0.012, b + 0.7 * U, t, 1)


def bottle(p: Parts, F, L, U, ctx: Context, *, neck: float = 0.3) -> None:
    r = 0.5 * min(F, L)
    b = -U / 2
    p.lathe([(0, 0), (0.95, 0), (1.0, 0.02 * U), (1.0, 0.6 * U), (neck, 0.8 * U), (neck, 0.97 * U), (0, 0.97 * U)],
            0, 0, r, r, 0, z0=b)
    p.cyl(0, 0, b + 0.9 * U, U / 2, r * neck * 1.1, slot=2)
    p.cyl(0, 0, b + 0.25 * U, b + 0.5 * U, r * 1.01, slot=1)


def wine_bottle(p, F, L, U, ctx):
    bottle(p, F, L, U, ctx, neck=0.28)


def soap_bottle(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    if ctx.rng.random() < 0.5:
        p.box(-F / 2 * 0.9, F / 2 * 0.9, -L / 2 * 0.9, L / 2 * 0.9, b, b + 0.72 * U, 0)
    else:
        p.cyl(0, 0, b, b + 0.72 * U, 0.45 * F, 0.45 * L, 0)
    p.cyl(0, 0, b + 0.72 * U, b + 0.85 * U, 0.12 * min(F, L), slot=2)
    p.cyl(0, 0, b + 0.85 * U, t, 0.08 * min(F, L), slot=1)
    p.box(0, F / 2, -0.008, 0.008, t - 0.04 * U - 0.01, t - 0.01 * U, 1)


def spray_bottle(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = 0.42 * min(F, L)
    p.lathe([(0, 0), (1, 0), (1, 0.62 * U), (0.5, 0.7 * U), (0, 0.7 * U)], 0, 0, r, r, 0, z0=b)
    p.box(-r * 0.5, F / 2, -r * 0.35, r * 0.35, b + 0.7 * U, t, 1)
    p.box(r * 0.1, r * 0.4, -r * 0.12, r * 0.12, b + 0.55 * U, b + 0.72 * U, 2)


def shaker(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.cyl(0, 0, b, b + 0.72 * U, 0.45 * F, 0.45 * L, 0)
    p.lathe([(1, 0), (1, 0.08 * U), (0.7, 0.2 * U), (0, 0.28 * U)], 0, 0, 0.47 * F, 0.47 * L, 1, z0=b + 0.72 * U)


def candle(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.cyl(0, 0, b, t - 0.1 * U, 0.45 * F, 0.45 * L, 0)
    p.cyl(0, 0, t - 0.1 * U, t, 0.05 * min(F, L) + 0.002, slot=1)


def vase(p: Parts, F, L, U, ctx: Context) -> None:
    b = -U / 2
    style = int(ctx.rng.integers(3))
    prof = ([(0, 0), (0.6, 0), (1.0, 0.35 * U), (0.55, 0.8 * U), (0.7, U), (0, U)],
            [(0, 0), (0.8, 0), (0.9, 0.5 * U), (1.0, U), (0, U)],
            [(0, 0), (0.7, 0), (1.0, 0.2 * U), (1.0, 0.55 * U), (0.35, 0.85 * U), (0.45, U), (0, U)])[style]
    p.lathe(prof, 0, 0, F / 2, L / 2, 0, z0=b)


def garbage_can(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    if ctx.rng.random() < 0.5:
        p.lathe([(0, 0), (0.85, 0), (1.0, U * 0.97), (0.94, U * 0.97), (0.8, 0.05 * U), (0, 0.05 * U)], 0, 0,
                F / 2, L / 2, 0, z0=b)
        p.lathe([(1.0, U * 0.95), (1.02, U * 0.95), (1.02, U), (1.0, U)], 0, 0, F / 2 * 0.98, L / 2 * 0.98, 2, z0=b)
    else:
        p.box(-F / 2, F / 2, -L / 2, L / 2, b, t - 0.03, 0)
        p.box(-F / 2, F / 2, -L / 2, L / 2, t - 0.03, t, 1)
        p.cbox(F / 2 - 0.01, 0, b + 0.02, 0.02, 0.1, 0.03, 2)


def laundry_hamper(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.frustum(0, 0, b, t - 0.04, 0.44 * F, 0.5 * F, 0, sy=L / F)
    p.cyl(0, 0, t - 0.04, t, 0.5 * F, 0.5 * L, 1)


def box_shape(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, t - 0.005, 0)
    ax = _long_axis(F, L)
    long = F if ax == 0 else L
    _along(p, ax, -long / 2, long / 2, -0.025, 0.025, t - 0.005, t, 1)


def safe(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2 - 0.02, -L / 2, L / 2, b, t, 0)
    p.box(F / 2 - 0.02, F / 2 - 0.005, -L / 2 + 0.03, L / 2 - 0.03, b + 0.03, t - 0.03, 1)
    p.cyl(0, 0, F / 2 - 0.005, F / 2, 0.05, axis=0, slot=2)
    p.box(F / 2 - 0.005, F / 2, -L / 2 + 0.06, -L / 2 + 0.08, -0.08, 0.08, 2)


# produce and small things -------------------------------------------------------------------------
def round_fruit(p: Parts, F, L, U, ctx: Context, *, stem: bool = True) -> None:
    p.ellipsoid(0, 0, -0.02 * U, F / 2, L / 2, U * 0.48, 0)
    if stem:
        p.cyl(0, 0, U * 0.4, U / 2, 0.08 * min(F, L), slot=2)


def apple(p, F, L, U, ctx):
    round_fruit(p, F, L, U, ctx)


def tomato(p: Parts, F, L, U, ctx: Context) -> None:
    p.ellipsoid(0, 0, -0.03 * U, F / 2, L / 2, U * 0.46, 0)
    p.cyl(0, 0, U * 0.38, U / 2, 0.22 * min(F, L), slot=1, n=6)


def plain_ellipsoid(p, F, L, U, ctx):
    p.ellipsoid(0, 0, 0, F / 2, L / 2, U / 2, 0)


def lettuce(p: Parts, F, L, U, ctx: Context) -> None:
    p.ellipsoid(0, 0, 0, F / 2 * 0.9, L / 2 * 0.9, U / 2 * 0.9, 0)
    for k in range(5):
        a = k * 2 * math.pi / 5
        p.ellipsoid(0.25 * F * math.cos(a), 0.25 * L * math.sin(a), -0.05 * U, F / 4, L / 4, U * 0.42, 1, n=8)


def bread(p: Parts, F, L, U, ctx: Context) -> None:
    b = -U / 2
    p.box(-F / 2 * 0.95, F / 2 * 0.95, -L / 2 * 0.95, L / 2 * 0.95, b, b + 0.45 * U, 0)
    p.ellipsoid(0, 0, b + 0.45 * U, F / 2, L / 2, 0.55 * U, 1)


def pillow(p: Parts, F, L, U, ctx: Context) -> None:
    p.box(-F / 2 * 0.85, F / 2 * 0.85, -L / 2 * 0.85, L / 2 * 0.85, -U / 2 * 0.6, U / 2 * 0.6, 0)
    p.ellipsoid(0, 0, 0, F / 2, L / 2, U / 2, 0, n=12)


def basketball(p: Parts, F, L, U, ctx: Context) -> None:
    p.ellipsoid(0, 0, 0, F / 2, L / 2, U / 2, 0, n=14)
    p.cyl(0, 0, -0.01 * U, 0.01 * U, F / 2 * 1.01, L / 2 * 1.01, 1, n=14)


def teddy_bear(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    p.ellipsoid(0, 0, b + 0.3 * U, r * 0.8, r * 0.9, 0.3 * U, 0)
    p.ellipsoid(0, 0, t - 0.2 * U, r * 0.6, r * 0.6, 0.2 * U, 0)
    for s in (-1, 1):
        p.ellipsoid(0, s * r * 0.45, t - 0.05 * U, r * 0.15, r * 0.15, 0.06 * U, 0, n=6)
        p.ellipsoid(r * 0.3, s * r * 0.75, b + 0.35 * U, r * 0.2, r * 0.2, 0.15 * U, 0, n=6)
        p.ellipsoid(r * 0.55, s * r * 0.4, b + 0.08 * U, r * 0.3, r * 0.2, 0.08 * U, 0, n=6)
    p.ellipsoid(r * 0.5, 0, t - 0.22 * U, r * 0.15, r * 0.18, 0.06 * U, 1, n=6)


def statue(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.12 * U, 1)
    p.ellipsoid(0, 0, b + 0.45 * U, F / 2 * 0.6, L / 2 * 0.6, 0.3 * U, 0)
    p.ellipsoid(0, 0, t - 0.12 * U, F / 2 * 0.35, L / 2 * 0.35, 0.12 * U, 0)


def decor(p: Parts, F, L, U, ctx: Context) -> None:
    b = -U / 2
    p.cyl(0, 0, b, b + 0.15 * U, F / 2, L / 2, 2)
    p.ellipsoid(0, 0, b + 0.55 * U, F / 2 * 0.8, L / 2 * 0.8, 0.4 * U, 0)


def flat_item(p: Parts, F, L, U, ctx: Context, *, screen: bool = False, stripe: bool = False,
              buttons: bool = False) -> None:
    """A slab (phone, card, remote) with a face detail on its largest face."""
    dims = np.array([F, L, U])
    thin = int(np.argmin(dims))
    lo, hi = -dims / 2, dims / 2
    p.box(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2], 0)
    face_lo, face_hi = lo * 0.85, hi * 0.85
    face_lo[thin], face_hi[thin] = hi[thin], hi[thin] + 0.001
    if screen:
        p.box(face_lo[0], face_hi[0], face_lo[1], face_hi[1], face_lo[2], face_hi[2], 1)
    if stripe or buttons:
        others = [i for i in range(3) if i != thin]
        long = max(others, key=lambda i: dims[i])
        short = next(i for i in others if i != long)
        n = 3 if buttons else 1
        for k in range(n):
            a, c = face_lo.copy(), face_hi.copy()
            span = dims[long] * 0.85
            a[long] = -span / 2 + (k + 0.2) * span / n
            c[long] = a[long] + 0.5 * span / n
            a[short], c[short] = -dims[short] * 0.3, dims[short] * 0.3
            p.box(a[0], c[0], a[1], c[1], a[2], c[2], 1 if k % 2 == 0 else 2)


def book(p: Parts, F, L, U, ctx: Context) -> None:
    dims = np.array([F, L, U])
    thin = int(np.argmin(dims))
    lo, hi = -dims / 2, dims / 2
    cover = min(0.004, dims[thin] * 0.2)
    for side in (-1, 1):
        a, c = lo.copy(), hi.copy()
        if side < 0:
            c[thin] = lo[thin] + cover
        else:
            a[thin] = hi[thin] - cover
        p.box(a[0], c[0], a[1], c[1], a[2], c[2], 0)
    others = [i for i in range(3) if i != thin]
    spine = others[0] if dims[others[0]] >= dims[others[1]] else others[1]
    pages_lo, pages_hi = lo.copy(), hi.copy()
    pages_lo[thin] += cover
    pages_hi[thin] -= cover
    for i in others:
        pages_hi[i] -= 0.006
        pages_lo[i] += 0.006 if i != spine else 0.0
    a, c = lo.copy(), hi.copy()
    c[spine] = lo[spine] + 0.006
    p.box(a[0], c[0], a[1], c[1], a[2], c[2], 0)
    p.box(pages_lo[0], pages_hi[0], pages_lo[1], pages_hi[1], pages_lo[2], pages_hi[2], 1)


def newspaper(p: Parts, F, L, U, ctx: Context) -> None:
    b = -U / 2
    h = U / 3
    for k in range(3):
        off = 0.01 * (k - 1)
        p.box(-F / 2 + 0.01 + off, F / 2 - 0.01 + off, -L / 2 + 0.01, L / 2 - 0.01, b + k * h, b + (k + 1) * h,
              k % 2)


def cd(p: Parts, F, L, U, ctx: Context) -> None:
    b = -U / 2
    p.lathe([(0.15, 0), (1, 0), (1, U), (0.15, U), (0.15, 0)], 0, 0, F / 2, L / 2, 0, n=16, z0=b)
    p.lathe([(0.3, U), (0.8, U), (0.8, U * 1.01), (0.3, U * 1.01)], 0, 0, F / 2, L / 2, 1, n=16, z0=b)


def thin_cloth(p: Parts, F, L, U, ctx: Context) -> None:
    dims = np.array([F, L, U])
    thin = int(np.argmin(dims))
    lo, hi = -dims / 2, dims / 2
    p.box(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2], 0)
    others = [i for i in range(3) if i != thin]
    band = others[0] if others[0] != 2 else others[1]
    if 2 in others:  # hanging: a hem near the bottom
        band = 2
    a, c = lo.copy(), hi.copy()
    a[thin], c[thin] = lo[thin] - 0.001, hi[thin] + 0.001
    a[band] = lo[band] + 0.08 * dims[band]
    c[band] = lo[band] + 0.16 * dims[band]
    p.box(a[0], c[0], a[1], c[1], a[2], c[2], 1)


def sponge(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.65 * U, 0)
    p.box(-F / 2, F / 2, -L / 2, L / 2, b + 0.65 * U, t, 1)


def tissue_box(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, t - 0.2 * U, 0)
    p.ellipsoid(0, 0, t - 0.2 * U, F / 4, L / 4, 0.2 * U, 1, n=8)


def roll(p: Parts, F, L, U, ctx: Context, *, holder: bool = False) -> None:
    """A paper roll: vertical, or lying along its longest horizontal side when it hangs."""
    parent_labels = {r.split('|')[0] for r in ctx.obj.parent_receptacles}
    b = -U / 2
    if 'ToiletPaperHanger' in parent_labels or (U < 0.8 * max(F, L) and not holder):
        ax = _long_axis(F, L)
        long, short = (F, L) if ax == 0 else (L, F)
        r = min(short, U) / 2
        cx_across = 0.0
        p.cyl(cx_across, 0, -long / 2, long / 2, r, r, 0, axis=ax)
        p.cyl(cx_across, 0, -long / 2 - 0.001, long / 2 + 0.001, r * 0.35, r * 0.35, 1, axis=ax)
        return
    r = min(F, L) / 2
    p.cyl(0, 0, b + (0.03 if holder else 0), U / 2, r * 0.95, slot=0)
    p.cyl(0, 0, b, U / 2 + 0.0, r * 0.3, slot=1)
    if holder:
        p.cyl(0, 0, b, b + 0.03, r, slot=2)


def paper_towel(p, F, L, U, ctx):
    roll(p, F, L, U, ctx, holder=True)


def foil(p: Parts, F, L, U, ctx: Context) -> None:
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    _along(p, ax, -long / 2 + 0.004, long / 2 - 0.004, -short / 2 * 0.98, short / 2 * 0.98, -U / 2 * 0.98,
           U / 2 * 0.98, 1)
    cap = min(0.004, long / 10)
    for a0, a1 in ((-long / 2, -long / 2 + cap), (long / 2 - cap, long / 2)):
        _along(p, ax, a0, a1, -short / 2, short / 2, -U / 2, U / 2, 0)


def _long3(F, L, U) -> int:
    return int(np.argmax([F, L, U]))


def stick(p: Parts, F, L, U, ctx: Context, *, tip: float = 0.15, r_tip: float = 0.3, taper: bool = False) -> None:
    """A pen, pencil or bat: a cylinder along the box's longest side, with a tip."""
    dims = [F, L, U]
    ax = _long3(F, L, U)
    others = [dims[i] for i in range(3) if i != ax]
    r = min(others) / 2
    length = dims[ax]
    z0, z1 = -length / 2, length / 2
    if taper:
        p.lathe([(0, 0), (0.55, 0), (0.45, 0.55 * length), (1.0, 0.97 * length), (0.8, length), (0, length)], 0, 0,
                r, r, 0, axis=ax, z0=z0)
        return
    p.cyl(0, 0, z0 + tip * length, z1, r, r, 0, axis=ax)
    p.frustum(0, 0, z0, z0 + tip * length, r * r_tip, r, 1, axis=ax)


def pen(p, F, L, U, ctx):
    stick(p, F, L, U, ctx, tip=0.08)


def pencil(p, F, L, U, ctx):
    stick(p, F, L, U, ctx, tip=0.12, r_tip=0.1)


def baseball_bat(p, F, L, U, ctx):
    stick(p, F, L, U, ctx, taper=True)


def utensil(p: Parts, F, L, U, ctx: Context, *, head: str) -> None:
    """A handle along the longest horizontal side and a head: blade, fork, spoon, spatula, ladle."""
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    b = -U / 2
    h = min(U, 0.02)
    split = -long / 2 + 0.5 * long
    hw = min(short, 0.025) / 2
    _along(p, ax, -long / 2, split, -hw, hw, b, b + min(h, 0.015), 1)
    if head == 'blade':
        _along(p, ax, split, long / 2, -min(short, 0.04) / 2, min(short, 0.04) / 2, b, b + 0.004, 0)
    elif head == 'fork':
        neck = split + 0.3 * (long / 2 - split) + 0.02
        _along(p, ax, split, neck, -short / 2 * 0.8, short / 2 * 0.8, b, b + 0.004, 0)
        for k in (-1, 0, 1):
            _along(p, ax, split + 0.02, long / 2, k * short * 0.3 - 0.002, k * short * 0.3 + 0.002, b, b + 0.004, 0)
    elif head == 'spoon':
        c = (split + long / 2) / 2
        cx, cy = (c, 0.0) if ax == 0 else (0.0, c)
        rx, ry = ((long / 2 - split) / 2, short / 2) if ax == 0 else (short / 2, (long / 2 - split) / 2)
        p.ellipsoid(cx, cy, b + U / 2 * 0.5, rx, ry, max(U / 2 * 0.5, 0.004), 0, n=8)
    elif head == 'spatula':
        _along(p, ax, split, long / 2, -short / 2, short / 2, b, b + 0.005, 0)
    else:  # ladle: a bowl at the end
        r = min(short / 2, (long / 2 - split) / 2)
        c = long / 2 - r
        cx, cy = (c, 0.0) if ax == 0 else (0.0, c)
        _open_vessel(p, F, L, min(U, 2 * r), 0.5, 0.1, 0, cx, cy, r, r)
        _along(p, ax, -long / 2, c - r, -hw, hw, b + 0.6 * U, b + 0.6 * U + 0.01, 1)


def tennis_racket(p: Parts, F, L, U, ctx: Context) -> None:
    dims = np.array([F, L, U])
    ax = _long3(F, L, U)
    thin = int(np.argmin(dims))
    width = next(i for i in range(3) if i not in (ax, thin))
    length = dims[ax]

    def put(a0, a1, w0, w1, t0, t1, slot):
        lo, hi = np.zeros(3), np.zeros(3)
        lo[ax], hi[ax], lo[width], hi[width], lo[thin], hi[thin] = a0, a1, w0, w1, t0, t1
        p.box(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2], slot)

    th = dims[thin] / 2
    put(-length / 2, -length / 2 + 0.4 * length, -0.015, 0.015, -th, th, 1)
    hc = -length / 2 + 0.7 * length
    ra, rw = 0.3 * length, dims[width] / 2
    for k in range(12):
        a0, a1 = 2 * math.pi * k / 12, 2 * math.pi * (k + 1) / 12
        pa = hc + ra * np.array([math.cos(a0), math.cos(a1)])
        pw = rw * np.array([math.sin(a0), math.sin(a1)])
        put(pa.min() - 0.01, pa.max() + 0.01, pw.min() - 0.01, pw.max() + 0.01, -th, th, 0)
    put(hc - ra * 0.9, hc + ra * 0.9, -rw * 0.85, rw * 0.85, -0.002, 0.002, 2)


def dumbbell(p: Parts, F, L, U, ctx: Context) -> None:
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    r = min(short, U) / 2
    p.cyl(0, 0, -long / 2, long / 2, r * 0.3, r * 0.3, 1, axis=ax)
    disc = 0.28 * long
    p.cyl(0, 0, -long / 2, -long / 2 + disc, r, r, 0, axis=ax)
    p.cyl(0, 0, long / 2 - disc, long / 2, r, r, 0, axis=ax)


def boots(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    w = short / 2 - 0.01
    for s in (-1, 1):
        w0, w1 = sorted((s * 0.005, s * (0.005 + w)))
        _along(p, ax, -long / 2, long / 2, w0, w1, b, b + 0.03, 1)
        _along(p, ax, -long / 2, long / 2, w0 + 0.005, w1 - 0.005, b + 0.03, b + 0.12, 0)
        _along(p, ax, -long / 2, -long / 2 + 0.45 * long, w0 + 0.005, w1 - 0.005, b + 0.12, t, 0)


def plunger(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    p.frustum(0, 0, b, b + 0.15 * U, r, r * 0.4, 1)
    p.cyl(0, 0, b + 0.15 * U, t, 0.015, slot=0)


def scrub_brush(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    if U > 1.5 * max(F, L):  # a toilet brush in its holder
        p.lathe([(0, 0), (1, 0), (1, 0.35 * U), (0.9, 0.35 * U), (0, 0.05 * U)], 0, 0, r, r, 0, z0=b)
        p.cyl(0, 0, b + 0.35 * U, t - 0.03, 0.012, slot=2)
        p.ellipsoid(0, 0, t - 0.03, 0.03, 0.03, 0.03, 1, n=8)
        return
    p.box(-F / 2, F / 2, -L / 2, L / 2, b + 0.4 * U, t, 0)
    p.box(-F / 2 + 0.005, F / 2 - 0.005, -L / 2 + 0.005, L / 2 - 0.005, b, b + 0.4 * U, 1)


def watering_can(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    r = min(short / 2, 0.3 * long)
    c = -long / 2 + r
    cx, cy = (c, 0.0) if ax == 0 else (0.0, c)
    p.cyl(cx, cy, b, b + 0.7 * U, r, slot=0)
    _along(p, ax, c + r * 0.9, long / 2, -0.015, 0.015, b + 0.3 * U, b + 0.36 * U, 1)
    _along(p, ax, long / 2 - 0.05, long / 2, -0.03, 0.03, b + 0.3 * U, b + 0.6 * U, 1)
    _along(p, ax, c - r * 0.6, c + r * 0.6, -0.012, 0.012, t - 0.05, t, 2)


def house_plant(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    pot_h = _clamp(0.35 * U, 0.05, 0.4)
    p.frustum(0, 0, b, b + pot_h, 0.3 * min(F, L), 0.42 * min(F, L), 0, sy=L / F if F > 0 else 1)
    p.cyl(0, 0, b + pot_h - 0.01, b + pot_h, 0.38 * F, 0.38 * L, 2)
    n = 3 + int(ctx.rng.integers(3))
    for k in range(n):
        a = ctx.rng.uniform(0, 2 * math.pi)
        rr = ctx.rng.uniform(0.0, 0.2)
        cz = b + pot_h + (t - b - pot_h) * ctx.rng.uniform(0.35, 0.6)
        hz = min(t - cz, cz - b - pot_h)
        p.ellipsoid(rr * F * math.cos(a), rr * L * math.sin(a), cz, F * 0.3, L * 0.3, hz, 1, n=8)


def floor_lamp(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    p.cyl(0, 0, b, b + 0.03, r * 0.6, slot=0)
    p.cyl(0, 0, b + 0.03, t - 0.25 * U, 0.015, slot=0)
    p.frustum(0, 0, t - 0.28 * U, t, r, r * 0.6, 1)


def desk_lamp(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    p.cyl(0, 0, b, b + 0.03, r * 0.6, slot=0)
    p.cyl(0, 0, b + 0.03, t - 0.35 * U, 0.012, slot=0)
    p.frustum(0, 0, t - 0.4 * U, t, r, r * 0.55, 1)


def vacuum(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.12 * U, 1)
    p.cyl(-0.1 * F, 0, b + 0.12 * U, b + 0.6 * U, 0.3 * min(F, L), slot=0)
    p.cyl(-0.1 * F, 0, b + 0.6 * U, t, 0.015, slot=2)
    p.box(-0.1 * F - 0.01, -0.1 * F + 0.01, -0.08, 0.08, t - 0.03, t, 2)


def garbage_bag(p: Parts, F, L, U, ctx: Context) -> None:
    p.ellipsoid(0, 0, -0.1 * U, F / 2, L / 2, 0.4 * U, 0)
    p.ellipsoid(0, 0, 0.38 * U, 0.12 * F, 0.12 * L, 0.12 * U, 0, n=8)


def alarm_clock(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2 - 0.005, -L / 2, L / 2, b, t - 0.15 * U, 0)
    p.box(F / 2 - 0.005, F / 2, -L / 2 * 0.75, L / 2 * 0.75, b + 0.15 * U, t - 0.3 * U, 1)
    for s in (-1, 1):
        p.ellipsoid(0, s * L / 4, t - 0.1 * U, F / 4, L / 6, 0.1 * U, 2, n=8)


def watch(p: Parts, F, L, U, ctx: Context) -> None:
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    b = -U / 2
    _along(p, ax, -long / 2, long / 2, -short / 4, short / 4, b, b + 0.4 * U, 2)
    r = short / 2
    p.cyl(0, 0, b, b + U, r, slot=0, n=14)
    p.cyl(0, 0, b + U * 0.98, b + U, r * 0.8, slot=1, n=14)


def key_chain(p: Parts, F, L, U, ctx: Context) -> None:
    b = -U / 2
    r = min(F, L) * 0.3
    p.lathe([(0.6, 0), (1, 0), (1, U), (0.6, U), (0.6, 0)], -F / 2 + r, 0, r, r, 0, n=10, z0=b)
    p.box(-F / 2 + 1.6 * r, F / 2, -L * 0.15, L * 0.15, b, b + min(U, 0.004), 1)
    p.box(-F / 2 + 1.6 * r, F / 2 * 0.6, L * 0.2, L * 0.45, b, b + min(U, 0.004), 0)


# bathroom and kitchen fixtures ----------------------------------------------------------------------
def _shell(p: Parts, F, L, U, hole, slot: int, rim_slot: int, wall: float = 0.03) -> None:
    """An open-topped shell (sink, tub): rim around ``hole`` (x0, x1, y0, y1), walls, bottom."""
    b, t = -U / 2, U / 2
    x0, x1, y0, y1 = hole
    rim = min(0.03, U * 0.2)
    p.box(-F / 2, x0, -L / 2, L / 2, t - rim, t, rim_slot)
    p.box(x1, F / 2, -L / 2, L / 2, t - rim, t, rim_slot)
    p.box(x0, x1, -L / 2, y0, t - rim, t, rim_slot)
    p.box(x0, x1, y1, L / 2, t - rim, t, rim_slot)
    p.box(-F / 2, -F / 2 + wall, -L / 2, L / 2, b, t - rim, slot)
    p.box(F / 2 - wall, F / 2, -L / 2, L / 2, b, t - rim, slot)
    p.box(-F / 2 + wall, F / 2 - wall, -L / 2, -L / 2 + wall, b, t - rim, slot)
    p.box(-F / 2 + wall, F / 2 - wall, L / 2 - wall, L / 2, b, t - rim, slot)
    p.box(-F / 2 + wall, F / 2 - wall, -L / 2 + wall, L / 2 - wall, b, b + wall, slot)


def _basin_hole(F, L, ctx: Context, basin_label: str, margin: float) -> tuple[float, float, float, float]:
    basins = [o for o in ctx.children({basin_label})]
    if basins:
        pts = ctx.to_local(basins[0].oriented.corners())
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        x0, x1 = max(lo[0], -F / 2 + 0.02), min(hi[0], F / 2 - 0.02)
        y0, y1 = max(lo[1], -L / 2 + 0.02), min(hi[1], L / 2 - 0.02)
        if x1 - x0 > 0.05 and y1 - y0 > 0.05:
            return x0, x1, y0, y1
    return -F / 2 + margin * F, F / 2 - margin * F, -L / 2 + margin * L, L / 2 - margin * L


def sink(p: Parts, F, L, U, ctx: Context) -> None:
    hole = _basin_hole(F, L, ctx, 'SinkBasin', 0.15)
    if U > 0.5:  # a pedestal sink: a column under a basin
        top = min(0.25, 0.35 * U)
        _shell(p, F, L, top, hole, 0, 0)
        for part in (p.vertices[-9:]):
            part[:, 2] += U / 2 - top / 2
        p.frustum(-0.1 * F, 0, -U / 2, U / 2 - top, 0.2 * min(F, L), 0.12 * min(F, L), 0)
        return
    _shell(p, F, L, U, hole, 0, 0)


def basin(p: Parts, F, L, U, ctx: Context) -> None:
    """SinkBasin / BathtubBasin: the inner surface, 5 mm inside its box (no surface shared with the sink)."""
    e = 0.005
    b, t = -U / 2 + e, U / 2 - 0.01
    w = 0.004
    p.box(-F / 2 + e, F / 2 - e, -L / 2 + e, L / 2 - e, b, b + w, 0)
    p.box(-F / 2 + e, -F / 2 + e + w, -L / 2 + e, L / 2 - e, b, t, 0)
    p.box(F / 2 - e - w, F / 2 - e, -L / 2 + e, L / 2 - e, b, t, 0)
    p.box(-F / 2 + e, F / 2 - e, -L / 2 + e, -L / 2 + e + w, b, t, 0)
    p.box(-F / 2 + e, F / 2 - e, L / 2 - e - w, L / 2 - e, b, t, 0)
    p.cyl(0, 0, b + w, b + w + 0.002, min(F, L) * 0.06, slot=2, n=8)


def bathtub(p: Parts, F, L, U, ctx: Context) -> None:
    _shell(p, F, L, U, _basin_hole(F, L, ctx, 'BathtubBasin', 0.1), 0, 1, wall=0.06)


def toilet(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    tank = _clamp(0.3 * F, 0.15, 0.25)
    seat = b + _clamp(0.55 * U, 0.35, 0.45)
    bowl_c = (-F / 2 + tank + F / 2) / 2
    rf, rl = (F - tank) / 2, L / 2 * 0.8
    p.frustum(bowl_c, 0, b, seat - 0.03, 0.5 * rf, rf, 0, sy=rl / rf)
    p.lathe([(0.6, 0), (1, 0), (1, 0.03), (0.6, 0.03), (0.6, 0)], bowl_c, 0, rf, rl, 1, z0=seat - 0.03)
    p.box(-F / 2, -F / 2 + tank, -L / 2, L / 2, seat - 0.05, t - 0.02, 0)
    p.box(-F / 2 - 0.0, -F / 2 + tank + 0.01, -L / 2, L / 2, t - 0.02, t, 1)
    p.cbox(-F / 2 + tank * 0.5, L / 2 - 0.04, t - 0.06, 0.02, 0.03, 0.015, 2)


def faucet(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = _clamp(0.15 * min(F, L), 0.01, 0.03)
    bx = -F / 2 + r * 1.5
    p.cyl(bx, 0, b, b + 0.2 * U, r * 1.5, slot=0)
    p.cyl(bx, 0, b + 0.2 * U, t - r, r, slot=0)
    p.box(bx, F / 2, -r, r, t - 2 * r, t, 0)
    p.box(F / 2 - 2 * r, F / 2, -r, r, t - 0.3 * U, t - r, 0)
    p.cbox(bx, 0, t + 0.0 - r / 2, r, 0.6 * L, r, 1)


def shower_head(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    r = _clamp(0.4 * min(F, L), 0.03, 0.1)
    p.box(-F / 2, -F / 2 + 0.03, -0.015, 0.015, b, t, 1)
    p.box(-F / 2, F / 2 - r, -0.012, 0.012, t - 0.04, t - 0.015, 0)
    p.frustum(F / 2 - r, 0, t - 0.1, t - 0.04, r, 0.02, 0)


def stove_burner(p: Parts, F, L, U, ctx: Context) -> None:
    b, t = -U / 2, U / 2
    p.cyl(0, 0, b, b + U * 0.5, F / 2 * 0.95, L / 2 * 0.95, 0, n=16)
    p.box(-F / 2, F / 2, -0.006, 0.006, b + U * 0.5, t, 1)
    p.box(-0.006, 0.006, -L / 2, L / 2, b + U * 0.5, t, 1)
    p.lathe([(0.55, 0), (0.65, 0), (0.65, U * 0.5), (0.55, U * 0.5), (0.55, 0)], 0, 0, F / 2, L / 2, 1, n=16,
            z0=b + U * 0.5)


def stove_knob(p: Parts, F, L, U, ctx: Context) -> None:
    dims = np.array([F, L, U])
    thin = int(np.argmin(dims))
    others = [dims[i] for i in range(3) if i != thin]
    r = min(others) / 2
    if thin == 2:
        p.cyl(0, 0, -U / 2, U / 2, r, slot=0)
        p.box(-r * 0.9, r * 0.9, -r * 0.15, r * 0.15, U / 2, U / 2 + 0.002, 1)
        return
    axis = thin
    p.cyl(0, 0, -dims[thin] / 2, dims[thin] / 2, r, r, 0, axis=axis)
    ind = np.array([[-r * 0.15, r * 0.15]] * 3)
    ind[thin] = [dims[thin] / 2, dims[thin] / 2 + 0.002]
    ind[2] = [0, r * 0.9]
    p.box(ind[0][0], ind[0][1], ind[1][0], ind[1][1], ind[2][0], ind[2][1], 1)


# wall things -----------------------------------------------------------------------------------------
def _wall_frame(F, L, U):
    """(thin axis, width axis) of a flat thing on a wall: thin across it, width along it."""
    thin = 0 if F <= L else 1
    return thin, 1 - thin


def _panel(p: Parts, F, L, U, thin: int, d0, d1, w0, w1, z0, z1, slot: int) -> None:
    if thin == 0:
        p.box(d0, d1, w0, w1, z0, z1, slot)
    else:
        p.box(w0, w1, d0, d1, z0, z1, slot)


def framed(p: Parts, F, L, U, ctx: Context, *, border: float = 0.05, mullions: bool = False,
           sill: bool = False) -> None:
    """A window, painting or mirror: a frame around an inner panel."""
    thin, wide = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    bw = min(border, 0.2 * W, 0.2 * U)
    d0, d1 = -D / 2, D / 2
    _panel(p, F, L, U, thin, d0, d1, -W / 2, -W / 2 + bw, b, t, 0)
    _panel(p, F, L, U, thin, d0, d1, W / 2 - bw, W / 2, b, t, 0)
    _panel(p, F, L, U, thin, d0, d1, -W / 2 + bw, W / 2 - bw, b, b + bw, 0)
    _panel(p, F, L, U, thin, d0, d1, -W / 2 + bw, W / 2 - bw, t - bw, t, 0)
    mid = (d0 + d1) / 2
    pane = min(0.01, D / 4)
    _panel(p, F, L, U, thin, mid - pane / 2, mid + pane / 2, -W / 2 + bw, W / 2 - bw, b + bw, t - bw, 1)
    if mullions:
        _panel(p, F, L, U, thin, mid - D / 4, mid + D / 4, -0.02, 0.02, b + bw, t - bw, 0)
        _panel(p, F, L, U, thin, mid - D / 4, mid + D / 4, -W / 2 + bw, W / 2 - bw, -0.02, 0.02, 0)
    if sill:
        _panel(p, F, L, U, thin, d0, d1, -W / 2, W / 2, b, b + 0.03, 2)


def window(p, F, L, U, ctx):
    framed(p, F, L, U, ctx, border=0.06, mullions=True, sill=True)


def painting(p, F, L, U, ctx):
    framed(p, F, L, U, ctx, border=0.05)


def mirror(p, F, L, U, ctx):
    framed(p, F, L, U, ctx, border=0.03)


def poster(p: Parts, F, L, U, ctx: Context) -> None:
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, W / 2, -U / 2, U / 2, 0)


def blinds(p: Parts, F, L, U, ctx: Context) -> None:
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, W / 2, t - 0.04, t, 1)
    n = max(2, int((U - 0.04) / 0.05))
    for k in range(n):
        z = b + k * (U - 0.04) / n
        _panel(p, F, L, U, thin, -D / 2 * 0.9, D / 2 * 0.9, -W / 2 + 0.01, W / 2 - 0.01, z, z + 0.035, 0)


def curtains(p: Parts, F, L, U, ctx: Context) -> None:
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    n = max(2, int(W / 0.12))
    w = W / n
    for k in range(n):
        off = (D / 4) * (1 if k % 2 else -1)
        _panel(p, F, L, U, thin, off - D / 4, off + D / 4, -W / 2 + k * w, -W / 2 + (k + 1) * w, b, t - 0.04, 0)
    _panel(p, F, L, U, thin, -0.015, 0.015, -W / 2, W / 2, t - 0.04, t, 1)


def shower_door(p: Parts, F, L, U, ctx: Context) -> None:
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, -W / 2 + 0.03, b, t, 1)
    _panel(p, F, L, U, thin, -D / 2, D / 2, W / 2 - 0.03, W / 2, b, t, 1)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, W / 2, t - 0.03, t, 1)
    _panel(p, F, L, U, thin, -0.005, 0.005, -W / 2 + 0.03, W / 2 - 0.03, b, t - 0.03, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, W / 2 - 0.1, W / 2 - 0.08, -0.15, 0.15, 2)


def shower_glass(p: Parts, F, L, U, ctx: Context) -> None:
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    _panel(p, F, L, U, thin, -min(D, 0.01) / 2, min(D, 0.01) / 2, -W / 2, W / 2, -U / 2, U / 2, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, -W / 2 + 0.02, -U / 2, U / 2, 1)


def light_switch(p: Parts, F, L, U, ctx: Context) -> None:
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    _panel(p, F, L, U, thin, -D / 2, D / 2 * 0.3, -W / 2, W / 2, -U / 2, U / 2, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 6, W / 6, -U / 6, U / 6, 1)


def towel_holder(p: Parts, F, L, U, ctx: Context) -> None:
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    bar = min(0.02, U * 0.6)
    _panel(p, F, L, U, thin, -D / 2 * 0.2, D / 2, -W / 2 + 0.03, W / 2 - 0.03, t - bar, t, 0)
    for s in (-1, 1):
        _panel(p, F, L, U, thin, -D / 2, D / 2, s * W / 2 - 0.03 * (s > 0), s * W / 2 + 0.03 * (s < 0),
               b, t, 0)


def hand_towel_holder(p: Parts, F, L, U, ctx: Context) -> None:
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    _panel(p, F, L, U, thin, -D / 2, -D / 2 + 0.015, -0.02, 0.02, t - 0.06, t, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -0.01, 0.01, t - 0.03, t - 0.01, 0)
    _panel(p, F, L, U, thin, D / 2 - 0.015, D / 2, -W / 2, W / 2, t - 0.03, t - 0.01, 0)


def tp_hanger(p: Parts, F, L, U, ctx: Context) -> None:
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    _panel(p, F, L, U, thin, -D / 2, -D / 2 + 0.015, -W / 2 * 0.4, W / 2 * 0.4, -U / 2, U / 2, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, W / 2, -0.008, 0.008, 0)


def rounded_box(p: Parts, F, L, U, ctx: Context) -> None:
    """The fallback: a box with a slightly smaller lid."""
    p.box(-F / 2, F / 2, -L / 2, L / 2, -U / 2, U / 2 * 0.8, 0)
    p.box(-F / 2 * 0.95, F / 2 * 0.95, -L / 2 * 0.95, L / 2 * 0.95, U / 2 * 0.8, U / 2, 1)


BUILDERS: dict[str, Builder] = {
    'DiningTable': table, 'CoffeeTable': lambda p, F, L, U, c: table(p, F, L, U, c, shelf=True),
    'SideTable': side_table, 'Desk': desk, 'Chair': chair, 'Stool': stool, 'ArmChair': armchair, 'Sofa': sofa,
    'Ottoman': ottoman, 'Footstool': ottoman, 'Bed': bed, 'DogBed': dog_bed, 'Cabinet': cabinet,
    'Drawer': drawer, 'Dresser': dresser, 'TVStand': tv_stand, 'ShelvingUnit': shelving_unit, 'Shelf': shelf,
    'CounterTop': counter_top, 'Fridge': fridge, 'Microwave': microwave, 'Toaster': toaster,
    'CoffeeMachine': coffee_machine, 'Television': television, 'Desktop': desktop, 'Laptop': laptop,
    'Bowl': bowl, 'Plate': plate, 'Cup': cup, 'Mug': mug, 'Pot': pot, 'Pan': pan, 'Kettle': kettle,
    'Bottle': bottle, 'WineBottle': wine_bottle, 'SoapBottle': soap_bottle, 'SprayBottle': spray_bottle,
    'PepperShaker': shaker, 'SaltShaker': shaker, 'Candle': candle, 'Vase': vase, 'GarbageCan': garbage_can,
    'LaundryHamper': laundry_hamper, 'Box': box_shape, 'Safe': safe, 'Apple': apple, 'Tomato': tomato,
    'Potato': plain_ellipsoid, 'Egg': plain_ellipsoid, 'Lettuce': lettuce, 'Bread': bread, 'Pillow': pillow,
    'BasketBall': basketball, 'TeddyBear': teddy_bear, 'Statue': statue, 'RoomDecor': decor,
    'TableTopDecor': decor, 'Book': book, 'Newspaper': newspaper, 'CD': cd,
    'CellPhone': lambda p, F, L, U, c: flat_item(p, F, L, U, c, screen=True),
    'RemoteControl': lambda p, F, L, U, c: flat_item(p, F, L, U, c, buttons=True),
    'CreditCard': lambda p, F, L, U, c: flat_item(p, F, L, U, c, stripe=True),
    'Cloth': thin_cloth, 'Towel': thin_cloth, 'HandTowel': thin_cloth, 'DishSponge': sponge,
    'SoapBar': lambda p, F, L, U, c: p.ellipsoid(0, 0, 0, F / 2, L / 2, U / 2, 0, n=10),
    'TissueBox': tissue_box, 'ToiletPaper': roll, 'PaperTowelRoll': paper_towel, 'AluminumFoil': foil,
    'Pen': pen, 'Pencil': pencil, 'BaseballBat': baseball_bat,
    'Knife': lambda p, F, L, U, c: utensil(p, F, L, U, c, head='blade'),
    'ButterKnife': lambda p, F, L, U, c: utensil(p, F, L, U, c, head='blade'),
    'Fork': lambda p, F, L, U, c: utensil(p, F, L, U, c, head='fork'),
    'Spoon': lambda p, F, L, U, c: utensil(p, F, L, U, c, head='spoon'),
    'Spatula': lambda p, F, L, U, c: utensil(p, F, L, U, c, head='spatula'),
    'Ladle': lambda p, F, L, U, c: utensil(p, F, L, U, c, head='ladle'),
    'TennisRacket': tennis_racket, 'Dumbbell': dumbbell, 'Boots': boots, 'Plunger': plunger,
    'ScrubBrush': scrub_brush, 'WateringCan': watering_can, 'HousePlant': house_plant, 'FloorLamp': floor_lamp,
    'DeskLamp': desk_lamp, 'VacuumCleaner': vacuum, 'GarbageBag': garbage_bag, 'AlarmClock': alarm_clock,
    'Watch': watch, 'KeyChain': key_chain, 'Sink': sink, 'SinkBasin': basin, 'Bathtub': bathtub,
    'BathtubBasin': basin, 'Toilet': toilet, 'Faucet': faucet, 'ShowerHead': shower_head,
    'StoveBurner': stove_burner, 'StoveKnob': stove_knob, 'Window': window, 'Painting': painting,
    'Mirror': mirror, 'Poster': poster, 'Blinds': blinds, 'Curtains': curtains, 'ShowerCurtain': curtains,
    'ShowerDoor': shower_door, 'ShowerGlass': shower_glass, 'LightSwitch': light_switch,
    'TowelHolder': towel_holder, 'HandTowelHolder': hand_towel_holder, 'ToiletPaperHanger': tp_hanger,
}

# labels whose metadata yaw does not say where their front is: they face away from the nearest wall
FACE_ROOM = frozenset({'Cabinet', 'Drawer', 'Shelf', 'ShelvingUnit', 'TVStand', 'Dresser', 'Safe'})


def _room_facing_turns(scene: Scene, obj: SceneObject) -> int:
    """Quarter turns (0..3) that make the object's front face away from its nearest wall."""
    xmin, ymin, xmax, ymax = scene.extent
    cx, cy = obj.box.center[0], obj.box.center[1]
    gaps = {(1, 0): cx - xmin, (0, 1): cy - ymin, (-1, 0): xmax - cx, (0, -1): ymax - cy}
    front = np.array(min(gaps, key=gaps.get), float)  # away from the nearest wall
    fwd = obj.oriented.rotation[:2, 0]
    return max(range(4), key=lambda k: float(_turned(fwd, k) @ front))


def _turned(fwd: np.ndarray, k: int) -> np.ndarray:
    c, s = math.cos(k * math.pi / 2), math.sin(k * math.pi / 2)
    return np.array([c * fwd[0] - s * fwd[1], s * fwd[0] + c * fwd[1]])


def object_frame(scene: Scene, obj: SceneObject) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
    """(centre, rotation, (F, L, U)) of the frame an object's builder draws in."""
    ob = obj.oriented
    rot = ob.rotation.copy()
    size = tuple(float(s) for s in ob.size)
    if obj.label in FACE_ROOM:
        k = _room_facing_turns(scene, obj)
        if k:
            c, s = math.cos(k * math.pi / 2), math.sin(k * math.pi / 2)
            rot = rot @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
            if k % 2:
                size = (size[1], size[0], size[2])
    return np.asarray(ob.center, float), rot, size


def object_mesh(scene: Scene, obj: SceneObject, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices in map (N, 3), triangles (M, 3), material slots (M,)) of one object."""
    from essg_sim_bridge.layout import corner_pieces
    pieces = corner_pieces(scene, obj)
    if len(pieces) > 1:  # an L-shaped window or shower enclosure: one shape per pane
        frames = [(np.asarray(p.center, float), p.rotation, tuple(float(v) for v in p.size)) for p in pieces]
    else:
        frames = [object_frame(scene, obj)]
    out_v, out_f, out_s, count = [], [], [], 0
    for center, rot, (F, L, U) in frames:
        F, L, U = max(F, 1e-3), max(L, 1e-3), max(U, 1e-3)
        parts = Parts()
        ctx = Context(scene=scene, obj=obj, rng=rng, center=center, rotation=rot)
        try:
            BUILDERS.get(obj.label, rounded_box)(parts, F, L, U, ctx)
        except (ValueError, IndexError, ZeroDivisionError) as exc:
            raise ShapeError(f'{scene.name}: cannot build {obj.object_id}: {exc!r}') from exc
        if parts.count == 0:
            rounded_box(parts, F, L, U, ctx)
        v, f, slots = parts.arrays()
        out_v.append(center + v @ rot.T)
        out_f.append(f + count)
        out_s.append(slots)
        count += len(v)
    return np.concatenate(out_v), np.concatenate(out_f), np.concatenate(out_s)
