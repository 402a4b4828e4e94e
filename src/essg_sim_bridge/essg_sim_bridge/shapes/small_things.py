"""Builders of small things: produce, toys, decor, flat items, books, cloths, rolls, sticks, utensils, lamps."""
from __future__ import annotations

import math
from typing import Literal

import numpy as np

from essg_sim_bridge.shapes.parts import Context, Parts, _along, _clamp, _long_axis, _open_vessel


def round_fruit(p: Parts, F: float, L: float, U: float, ctx: Context, *, stem: bool = True) -> None:
    """A round fruit: an ellipsoid, with a stem if ``stem``."""
    p.ellipsoid(0, 0, -0.02 * U, F / 2, L / 2, U * 0.48, 0)
    if stem:
        p.cyl(0, 0, U * 0.4, U / 2, 0.08 * min(F, L), slot=2)


def apple(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """An apple: a round fruit with a stem."""
    round_fruit(p, F, L, U, ctx)


def tomato(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A tomato: an ellipsoid with a six-sided calyx."""
    p.ellipsoid(0, 0, -0.03 * U, F / 2, L / 2, U * 0.46, 0)
    p.cyl(0, 0, U * 0.38, U / 2, 0.22 * min(F, L), slot=1, n=6)


def plain_ellipsoid(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """An ellipsoid filling the box (potato, egg)."""
    p.ellipsoid(0, 0, 0, F / 2, L / 2, U / 2, 0)


def lettuce(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A lettuce: a head with five leaves around it."""
    p.ellipsoid(0, 0, 0, F / 2 * 0.9, L / 2 * 0.9, U / 2 * 0.9, 0)
    for k in range(5):
        a = k * 2 * math.pi / 5
        p.ellipsoid(0.25 * F * math.cos(a), 0.25 * L * math.sin(a), -0.05 * U, F / 4, L / 4, U * 0.42, 1, n=8)


def bread(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A loaf of bread: a block under a domed crust."""
    b = -U / 2
    p.box(-F / 2 * 0.95, F / 2 * 0.95, -L / 2 * 0.95, L / 2 * 0.95, b, b + 0.45 * U, 0)
    p.ellipsoid(0, 0, b + 0.45 * U, F / 2, L / 2, 0.55 * U, 1)


def pillow(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A pillow: a flattened block inside a puffed ellipsoid."""
    p.box(-F / 2 * 0.85, F / 2 * 0.85, -L / 2 * 0.85, L / 2 * 0.85, -U / 2 * 0.6, U / 2 * 0.6, 0)
    p.ellipsoid(0, 0, 0, F / 2, L / 2, U / 2, 0, n=12)


def basketball(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A basketball: a sphere with a seam band."""
    p.ellipsoid(0, 0, 0, F / 2, L / 2, U / 2, 0, n=14)
    p.cyl(0, 0, -0.01 * U, 0.01 * U, F / 2 * 1.01, L / 2 * 1.01, 1, n=14)


def teddy_bear(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A teddy bear: body, head, ears, arms, legs and a snout."""
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    p.ellipsoid(0, 0, b + 0.3 * U, r * 0.8, r * 0.9, 0.3 * U, 0)
    p.ellipsoid(0, 0, t - 0.2 * U, r * 0.6, r * 0.6, 0.2 * U, 0)
    for s in (-1, 1):
        p.ellipsoid(0, s * r * 0.45, t - 0.05 * U, r * 0.15, r * 0.15, 0.06 * U, 0, n=6)
        p.ellipsoid(r * 0.3, s * r * 0.75, b + 0.35 * U, r * 0.2, r * 0.2, 0.15 * U, 0, n=6)
        p.ellipsoid(r * 0.55, s * r * 0.4, b + 0.08 * U, r * 0.3, r * 0.2, 0.08 * U, 0, n=6)
    p.ellipsoid(r * 0.5, 0, t - 0.22 * U, r * 0.15, r * 0.18, 0.06 * U, 1, n=6)


def statue(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A statue: a plinth with a body and a head."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.12 * U, 1)
    p.ellipsoid(0, 0, b + 0.45 * U, F / 2 * 0.6, L / 2 * 0.6, 0.3 * U, 0)
    p.ellipsoid(0, 0, t - 0.12 * U, F / 2 * 0.35, L / 2 * 0.35, 0.12 * U, 0)


def decor(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A decoration: a round base under a rounded ornament."""
    b = -U / 2
    p.cyl(0, 0, b, b + 0.15 * U, F / 2, L / 2, 2)
    p.ellipsoid(0, 0, b + 0.55 * U, F / 2 * 0.8, L / 2 * 0.8, 0.4 * U, 0)


def flat_item(p: Parts, F: float, L: float, U: float, ctx: Context, *, screen: bool = False,
              stripe: bool = False, buttons: bool = False) -> None:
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


def cell_phone(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A cell phone: a slab with a screen."""
    flat_item(p, F, L, U, ctx, screen=True)


def remote_control(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A remote control: a slab with buttons."""
    flat_item(p, F, L, U, ctx, buttons=True)


def credit_card(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A credit card: a slab with a stripe."""
    flat_item(p, F, L, U, ctx, stripe=True)


def book(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A book: two covers, a spine and the pages between them."""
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


def newspaper(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A newspaper: three staggered layers."""
    b = -U / 2
    h = U / 3
    for k in range(3):
        off = 0.01 * (k - 1)
        p.box(-F / 2 + 0.01 + off, F / 2 - 0.01 + off, -L / 2 + 0.01, L / 2 - 0.01, b + k * h, b + (k + 1) * h,
              k % 2)


def cd(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A CD: a disc with a hole and a label ring."""
    b = -U / 2
    p.lathe([(0.15, 0), (1, 0), (1, U), (0.15, U), (0.15, 0)], 0, 0, F / 2, L / 2, 0, n=16, z0=b)
    p.lathe([(0.3, U), (0.8, U), (0.8, U * 1.01), (0.3, U * 1.01)], 0, 0, F / 2, L / 2, 1, n=16, z0=b)


def thin_cloth(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A cloth or towel: a thin slab with a band across it (a hem near the bottom when it hangs)."""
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


def sponge(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A dish sponge: a sponge layer under a scouring layer."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.65 * U, 0)
    p.box(-F / 2, F / 2, -L / 2, L / 2, b + 0.65 * U, t, 1)


def soap_bar(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A bar of soap: an ellipsoid filling the box."""
    p.ellipsoid(0, 0, 0, F / 2, L / 2, U / 2, 0, n=10)


def tissue_box(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A tissue box: a box with a tissue puffing out of the top."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, t - 0.2 * U, 0)
    p.ellipsoid(0, 0, t - 0.2 * U, F / 4, L / 4, 0.2 * U, 1, n=8)


def roll(p: Parts, F: float, L: float, U: float, ctx: Context, *, holder: bool = False) -> None:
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


def paper_towel(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A paper towel roll: an upright roll on a holder base."""
    roll(p, F, L, U, ctx, holder=True)


def foil(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """An aluminium foil box: a long carton with end caps."""
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    _along(p, ax, -long / 2 + 0.004, long / 2 - 0.004, -short / 2 * 0.98, short / 2 * 0.98, -U / 2 * 0.98,
           U / 2 * 0.98, 1)
    cap = min(0.004, long / 10)
    for a0, a1 in ((-long / 2, -long / 2 + cap), (long / 2 - cap, long / 2)):
        _along(p, ax, a0, a1, -short / 2, short / 2, -U / 2, U / 2, 0)


def _long3(F: float, L: float, U: float) -> int:
    """The index (0, 1, 2) of the box's longest side."""
    return int(np.argmax([F, L, U]))


def stick(p: Parts, F: float, L: float, U: float, ctx: Context, *, tip: float = 0.15, r_tip: float = 0.3,
          taper: bool = False) -> None:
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


def pen(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A pen: a stick with a short tip."""
    stick(p, F, L, U, ctx, tip=0.08)


def pencil(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A pencil: a stick with a sharpened tip."""
    stick(p, F, L, U, ctx, tip=0.12, r_tip=0.1)


def baseball_bat(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A baseball bat: a tapered stick."""
    stick(p, F, L, U, ctx, taper=True)


def utensil(p: Parts, F: float, L: float, U: float, ctx: Context, *,
            head: Literal['blade', 'fork', 'spoon', 'spatula', 'ladle']) -> None:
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


def knife(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A knife or butter knife: a handle and a blade."""
    utensil(p, F, L, U, ctx, head='blade')


def fork(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A fork: a handle and a head with three tines."""
    utensil(p, F, L, U, ctx, head='fork')


def spoon(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A spoon: a handle and a shallow bowl."""
    utensil(p, F, L, U, ctx, head='spoon')


def spatula(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A spatula: a handle and a flat blade."""
    utensil(p, F, L, U, ctx, head='spatula')


def ladle(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A ladle: a handle and a deep bowl at its end."""
    utensil(p, F, L, U, ctx, head='ladle')


def tennis_racket(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A tennis racket: a handle and an oval frame of 12 segments around the strings."""
    dims = np.array([F, L, U])
    ax = _long3(F, L, U)
    thin = int(np.argmin(dims))
    width = next(i for i in range(3) if i not in (ax, thin))
    length = dims[ax]

    def put(a0: float, a1: float, w0: float, w1: float, t0: float, t1: float, slot: int) -> None:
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


def dumbbell(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A dumbbell: a bar with a disc at each end."""
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    r = min(short, U) / 2
    p.cyl(0, 0, -long / 2, long / 2, r * 0.3, r * 0.3, 1, axis=ax)
    disc = 0.28 * long
    p.cyl(0, 0, -long / 2, -long / 2 + disc, r, r, 0, axis=ax)
    p.cyl(0, 0, long / 2 - disc, long / 2, r, r, 0, axis=ax)


def boots(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A pair of boots side by side: soles, feet and shafts."""
    b, t = -U / 2, U / 2
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    w = short / 2 - 0.01
    for s in (-1, 1):
        w0, w1 = sorted((s * 0.005, s * (0.005 + w)))
        _along(p, ax, -long / 2, long / 2, w0, w1, b, b + 0.03, 1)
        _along(p, ax, -long / 2, long / 2, w0 + 0.005, w1 - 0.005, b + 0.03, b + 0.12, 0)
        _along(p, ax, -long / 2, -long / 2 + 0.45 * long, w0 + 0.005, w1 - 0.005, b + 0.12, t, 0)


def plunger(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A plunger: a rubber cup on a stick."""
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    p.frustum(0, 0, b, b + 0.15 * U, r, r * 0.4, 1)
    p.cyl(0, 0, b + 0.15 * U, t, 0.015, slot=0)


def scrub_brush(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A scrub brush: a block over bristles, or a toilet brush standing in its holder."""
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    if U > 1.5 * max(F, L):  # a toilet brush in its holder
        p.lathe([(0, 0), (1, 0), (1, 0.35 * U), (0.9, 0.35 * U), (0, 0.05 * U)], 0, 0, r, r, 0, z0=b)
        p.cyl(0, 0, b + 0.35 * U, t - 0.03, 0.012, slot=2)
        p.ellipsoid(0, 0, t - 0.03, 0.03, 0.03, 0.03, 1, n=8)
        return
    p.box(-F / 2, F / 2, -L / 2, L / 2, b + 0.4 * U, t, 0)
    p.box(-F / 2 + 0.005, F / 2 - 0.005, -L / 2 + 0.005, L / 2 - 0.005, b, b + 0.4 * U, 1)


def watering_can(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A watering can: a can with a spout, a rose and a handle."""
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


def house_plant(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A house plant: a pot with soil and three to five leaf clumps placed at random."""
    b, t = -U / 2, U / 2
    pot_h = _clamp(0.35 * U, 0.05, 0.4)
    p.frustum(0, 0, b, b + pot_h, 0.3 * min(F, L), 0.42 * min(F, L), 0, sy=L / F if F > 0 else 1)
    p.cyl(0, 0, b + pot_h - 0.01, b + pot_h, 0.38 * F, 0.38 * L, 2)
    n = 3 + int(ctx.rng.integers(3))
    for _ in range(n):
        a = ctx.rng.uniform(0, 2 * math.pi)
        rr = ctx.rng.uniform(0.0, 0.2)
        cz = b + pot_h + (t - b - pot_h) * ctx.rng.uniform(0.35, 0.6)
        hz = min(t - cz, cz - b - pot_h)
        p.ellipsoid(rr * F * math.cos(a), rr * L * math.sin(a), cz, F * 0.3, L * 0.3, hz, 1, n=8)


def floor_lamp(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A floor lamp: a base, a pole and a shade."""
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    p.cyl(0, 0, b, b + 0.03, r * 0.6, slot=0)
    p.cyl(0, 0, b + 0.03, t - 0.25 * U, 0.015, slot=0)
    p.frustum(0, 0, t - 0.28 * U, t, r, r * 0.6, 1)


def desk_lamp(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A desk lamp: a base, a stem and a shade."""
    b, t = -U / 2, U / 2
    r = min(F, L) / 2
    p.cyl(0, 0, b, b + 0.03, r * 0.6, slot=0)
    p.cyl(0, 0, b + 0.03, t - 0.35 * U, 0.012, slot=0)
    p.frustum(0, 0, t - 0.4 * U, t, r, r * 0.55, 1)


def vacuum(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A vacuum cleaner: a floor head, a canister, a pole and a handle."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.12 * U, 1)
    p.cyl(-0.1 * F, 0, b + 0.12 * U, b + 0.6 * U, 0.3 * min(F, L), slot=0)
    p.cyl(-0.1 * F, 0, b + 0.6 * U, t, 0.015, slot=2)
    p.box(-0.1 * F - 0.01, -0.1 * F + 0.01, -0.08, 0.08, t - 0.03, t, 2)


def garbage_bag(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A garbage bag: a full sack with a knot on top."""
    p.ellipsoid(0, 0, -0.1 * U, F / 2, L / 2, 0.4 * U, 0)
    p.ellipsoid(0, 0, 0.38 * U, 0.12 * F, 0.12 * L, 0.12 * U, 0, n=8)


def alarm_clock(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """An alarm clock: a body with a face and two bells."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2 - 0.005, -L / 2, L / 2, b, t - 0.15 * U, 0)
    p.box(F / 2 - 0.005, F / 2, -L / 2 * 0.75, L / 2 * 0.75, b + 0.15 * U, t - 0.3 * U, 1)
    for s in (-1, 1):
        p.ellipsoid(0, s * L / 4, t - 0.1 * U, F / 4, L / 6, 0.1 * U, 2, n=8)


def watch(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A watch: a strap with a round case and its face."""
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    b = -U / 2
    _along(p, ax, -long / 2, long / 2, -short / 4, short / 4, b, b + 0.4 * U, 2)
    r = short / 2
    p.cyl(0, 0, b, b + U, r, slot=0, n=14)
    p.cyl(0, 0, b + U * 0.98, b + U, r * 0.8, slot=1, n=14)


def key_chain(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A key chain: a ring with two keys."""
    b = -U / 2
    r = min(F, L) * 0.3
    p.lathe([(0.6, 0), (1, 0), (1, U), (0.6, U), (0.6, 0)], -F / 2 + r, 0, r, r, 0, n=10, z0=b)
    p.box(-F / 2 + 1.6 * r, F / 2, -L * 0.15, L * 0.15, b, b + min(U, 0.004), 1)
    p.box(-F / 2 + 1.6 * r, F / 2 * 0.6, L * 0.2, L * 0.45, b, b + min(U, 0.004), 0)
