"""Kitchen and table ware and other containers: dishes, cups, pots, bottles, vases, bins, boxes, a safe."""
from __future__ import annotations

from essg_sim_bridge.shapes.parts import Context, Parts, _along, _long_axis, _open_vessel


def bowl(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A bowl: an open shell with a wide flaring wall."""
    _open_vessel(p, F, L, U, 0.45, 0.08)


def plate(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A plate: a shallow dish with a raised rim."""
    b = -U / 2
    p.lathe([(0, 0), (0.62, 0), (0.7, U * 0.35), (1.0, U), (0.96, U), (0.66, U * 0.5), (0, U * 0.5)], 0, 0, F / 2,
            L / 2, 0, n=16, z0=b)


def cup(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A cup: an open shell with steep walls."""
    _open_vessel(p, F, L, U, 0.72, 0.1)


def mug(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A mug: a cup at one end of its box and a handle at the other."""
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


def pot(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A pot: a round open vessel with two side handles."""
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    r = min(short / 2, long / 2 * 0.85)
    _open_vessel(p, F, L, U, 0.96, 0.06, 0, 0, 0, r, r)
    t = U / 2
    for s in (-1, 1):
        _along(p, ax, s * r if s > 0 else -long / 2, long / 2 if s > 0 else -r, -0.02, 0.02, t - 0.2 * U,
               t - 0.1 * U, 2)


def pan(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A pan: a shallow round pan with a handle along its long side."""
    ax = _long_axis(F, L)
    long, short = (F, L) if ax == 0 else (L, F)
    r = min(short / 2, long / 2)
    c = -long / 2 + r
    cx, cy = (c, 0.0) if ax == 0 else (0.0, c)
    h = min(U, 0.06)
    b = -U / 2
    p.lathe([(0, 0), (0.85, 0), (1.0, h), (0.95, h), (0.8, 0.2 * h), (0, 0.2 * h)], cx, cy, r, r, 0, z0=b)
    _along(p, ax, c + r * 0.95, long / 2, -0.015, 0.015, b + h * 0.6, b + h * 0.6 + 0.02, 2)


def kettle(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A kettle: a rounded body with a spout, a side handle and a top handle."""
    b, t = -U / 2, U / 2
    r = 0.38 * min(F, L)
    p.lathe([(0, 0), (0.9, 0), (1.0, 0.3 * U), (0.8, 0.65 * U), (0.35, 0.72 * U), (0, 0.72 * U)], 0, 0, r, r,
            0, z0=b)
    p.frustum(0, 0, b + 0.3 * U, b + 0.6 * U, 0.05, 0.02, 0, axis=0)  # spout, along x from the body
    p.box(r * 0.9, F / 2, -0.015, 0.015, b + 0.45 * U, b + 0.55 * U, 0)
    p.box(-r * 0.6, r * 0.6, -0.012, 0.012, t - 0.06, t, 1)
    for s in (-1, 1):
        p.box(s * r * 0.6 - 0.012, s * r * 0.6 + 0.012, -0.012, 0.012, b + 0.7 * U, t, 1)


def bottle(p: Parts, F: float, L: float, U: float, ctx: Context, *, neck: float = 0.3) -> None:
    """A bottle: a body with a shoulder, a neck of radius ``neck`` (fraction), a cap and a label band."""
    r = 0.5 * min(F, L)
    b = -U / 2
    p.lathe([(0, 0), (0.95, 0), (1.0, 0.02 * U), (1.0, 0.6 * U), (neck, 0.8 * U), (neck, 0.97 * U), (0, 0.97 * U)],
            0, 0, r, r, 0, z0=b)
    p.cyl(0, 0, b + 0.9 * U, U / 2, r * neck * 1.1, slot=2)
    p.cyl(0, 0, b + 0.25 * U, b + 0.5 * U, r * 1.01, slot=1)


def wine_bottle(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A wine bottle: a bottle with a slender neck."""
    bottle(p, F, L, U, ctx, neck=0.28)


def soap_bottle(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A soap bottle: a square or round body with a pump and its nozzle."""
    b, t = -U / 2, U / 2
    if ctx.rng.random() < 0.5:
        p.box(-F / 2 * 0.9, F / 2 * 0.9, -L / 2 * 0.9, L / 2 * 0.9, b, b + 0.72 * U, 0)
    else:
        p.cyl(0, 0, b, b + 0.72 * U, 0.45 * F, 0.45 * L, 0)
    p.cyl(0, 0, b + 0.72 * U, b + 0.85 * U, 0.12 * min(F, L), slot=2)
    p.cyl(0, 0, b + 0.85 * U, t, 0.08 * min(F, L), slot=1)
    p.box(0, F / 2, -0.008, 0.008, t - 0.04 * U - 0.01, t - 0.01 * U, 1)


def spray_bottle(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A spray bottle: a body with a trigger head and a trigger."""
    b, t = -U / 2, U / 2
    r = 0.42 * min(F, L)
    p.lathe([(0, 0), (1, 0), (1, 0.62 * U), (0.5, 0.7 * U), (0, 0.7 * U)], 0, 0, r, r, 0, z0=b)
    p.box(-r * 0.5, F / 2, -r * 0.35, r * 0.35, b + 0.7 * U, t, 1)
    p.box(r * 0.1, r * 0.4, -r * 0.12, r * 0.12, b + 0.55 * U, b + 0.72 * U, 2)


def shaker(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A salt or pepper shaker: a cylinder with a domed cap."""
    b = -U / 2
    p.cyl(0, 0, b, b + 0.72 * U, 0.45 * F, 0.45 * L, 0)
    p.lathe([(1, 0), (1, 0.08 * U), (0.7, 0.2 * U), (0, 0.28 * U)], 0, 0, 0.47 * F, 0.47 * L, 1, z0=b + 0.72 * U)


def candle(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A candle: a cylinder with a wick."""
    b, t = -U / 2, U / 2
    p.cyl(0, 0, b, t - 0.1 * U, 0.45 * F, 0.45 * L, 0)
    p.cyl(0, 0, t - 0.1 * U, t, 0.05 * min(F, L) + 0.002, slot=1)


def vase(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A vase: one of three revolved profiles."""
    b = -U / 2
    style = int(ctx.rng.integers(3))
    prof = ([(0, 0), (0.6, 0), (1.0, 0.35 * U), (0.55, 0.8 * U), (0.7, U), (0, U)],
            [(0, 0), (0.8, 0), (0.9, 0.5 * U), (1.0, U), (0, U)],
            [(0, 0), (0.7, 0), (1.0, 0.2 * U), (1.0, 0.55 * U), (0.35, 0.85 * U), (0.45, U), (0, U)])[style]
    p.lathe(prof, 0, 0, F / 2, L / 2, 0, z0=b)


def garbage_can(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A garbage can: a tapered open bin with a rim, or a box with a lid and a pedal."""
    b, t = -U / 2, U / 2
    if ctx.rng.random() < 0.5:
        p.lathe([(0, 0), (0.85, 0), (1.0, U * 0.97), (0.94, U * 0.97), (0.8, 0.05 * U), (0, 0.05 * U)], 0, 0,
                F / 2, L / 2, 0, z0=b)
        p.lathe([(1.0, U * 0.95), (1.02, U * 0.95), (1.02, U), (1.0, U)], 0, 0, F / 2 * 0.98, L / 2 * 0.98, 2, z0=b)
    else:
        p.box(-F / 2, F / 2, -L / 2, L / 2, b, t - 0.03, 0)
        p.box(-F / 2, F / 2, -L / 2, L / 2, t - 0.03, t, 1)
        p.cbox(F / 2 - 0.01, 0, b + 0.02, 0.02, 0.1, 0.03, 2)


def laundry_hamper(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A laundry hamper: a widening basket with a lid."""
    b, t = -U / 2, U / 2
    p.frustum(0, 0, b, t - 0.04, 0.44 * F, 0.5 * F, 0, sy=L / F)
    p.cyl(0, 0, t - 0.04, t, 0.5 * F, 0.5 * L, 1)


def box_shape(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A box: a carton with a tape strip along its long side."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, t - 0.005, 0)
    ax = _long_axis(F, L)
    long = F if ax == 0 else L
    _along(p, ax, -long / 2, long / 2, -0.025, 0.025, t - 0.005, t, 1)


def safe(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A safe: a body with a door, a dial and a handle."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2 - 0.02, -L / 2, L / 2, b, t, 0)
    p.box(F / 2 - 0.02, F / 2 - 0.005, -L / 2 + 0.03, L / 2 - 0.03, b + 0.03, t - 0.03, 1)
    p.cyl(0, 0, F / 2 - 0.005, F / 2, 0.05, axis=0, slot=2)
    p.box(F / 2 - 0.005, F / 2, -L / 2 + 0.06, -L / 2 + 0.08, -0.08, 0.08, 2)
