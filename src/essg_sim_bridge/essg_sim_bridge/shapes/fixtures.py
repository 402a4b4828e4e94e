"""Bathroom and kitchen fixture builders: sinks and basins, bathtub, toilet, faucet, shower head, stove parts."""
from __future__ import annotations

import numpy as np

from essg_sim_bridge.shapes.parts import Context, Parts, _clamp


def _shell(p: Parts, F: float, L: float, U: float, hole: tuple[float, float, float, float], slot: int,
           rim_slot: int, wall: float = 0.03) -> None:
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


def _basin_hole(F: float, L: float, ctx: Context, basin_label: str, margin: float) -> tuple[float, float, float, float]:
    """The (x0, x1, y0, y1) opening of a shell: its basin's footprint, or ``margin`` inside the box."""
    basins = [o for o in ctx.children({basin_label})]
    if basins:
        pts = ctx.to_local(basins[0].oriented.corners())
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        x0, x1 = max(lo[0], -F / 2 + 0.02), min(hi[0], F / 2 - 0.02)
        y0, y1 = max(lo[1], -L / 2 + 0.02), min(hi[1], L / 2 - 0.02)
        if x1 - x0 > 0.05 and y1 - y0 > 0.05:
            return x0, x1, y0, y1
    return -F / 2 + margin * F, F / 2 - margin * F, -L / 2 + margin * L, L / 2 - margin * L


def sink(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A sink: a shell around its basin, on a pedestal if it is tall."""
    hole = _basin_hole(F, L, ctx, 'SinkBasin', 0.15)
    if U > 0.5:  # a pedestal sink: a column under a basin
        top = min(0.25, 0.35 * U)
        _shell(p, F, L, top, hole, 0, 0)
        for part in (p.vertices[-9:]):
            part[:, 2] += U / 2 - top / 2
        p.frustum(-0.1 * F, 0, -U / 2, U / 2 - top, 0.2 * min(F, L), 0.12 * min(F, L), 0)
        return
    _shell(p, F, L, U, hole, 0, 0)


def basin(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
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


def bathtub(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A bathtub: a thick-walled shell around its basin."""
    _shell(p, F, L, U, _basin_hole(F, L, ctx, 'BathtubBasin', 0.1), 0, 1, wall=0.06)


def toilet(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A toilet: a bowl with a seat ring, a tank with its lid and a flush lever."""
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


def faucet(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A faucet: a base, a riser and a spout, with a handle across."""
    b, t = -U / 2, U / 2
    r = _clamp(0.15 * min(F, L), 0.01, 0.03)
    bx = -F / 2 + r * 1.5
    p.cyl(bx, 0, b, b + 0.2 * U, r * 1.5, slot=0)
    p.cyl(bx, 0, b + 0.2 * U, t - r, r, slot=0)
    p.box(bx, F / 2, -r, r, t - 2 * r, t, 0)
    p.box(F / 2 - 2 * r, F / 2, -r, r, t - 0.3 * U, t - r, 0)
    p.cbox(bx, 0, t + 0.0 - r / 2, r, 0.6 * L, r, 1)


def shower_head(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A shower head: a wall plate, an arm and a head."""
    b, t = -U / 2, U / 2
    r = _clamp(0.4 * min(F, L), 0.03, 0.1)
    p.box(-F / 2, -F / 2 + 0.03, -0.015, 0.015, b, t, 1)
    p.box(-F / 2, F / 2 - r, -0.012, 0.012, t - 0.04, t - 0.015, 0)
    p.frustum(F / 2 - r, 0, t - 0.1, t - 0.04, r, 0.02, 0)


def stove_burner(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A stove burner: a round base with a grate cross and a flame ring."""
    b, t = -U / 2, U / 2
    p.cyl(0, 0, b, b + U * 0.5, F / 2 * 0.95, L / 2 * 0.95, 0, n=16)
    p.box(-F / 2, F / 2, -0.006, 0.006, b + U * 0.5, t, 1)
    p.box(-0.006, 0.006, -L / 2, L / 2, b + U * 0.5, t, 1)
    p.lathe([(0.55, 0), (0.65, 0), (0.65, U * 0.5), (0.55, U * 0.5), (0.55, 0)], 0, 0, F / 2, L / 2, 1, n=16,
            z0=b + U * 0.5)


def stove_knob(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A stove knob: a disc on its thinnest side with an indicator line."""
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
