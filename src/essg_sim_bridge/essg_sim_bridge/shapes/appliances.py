"""Appliance and electronics builders: fridge, microwave, toaster, coffee machine, screens and a laptop."""
from __future__ import annotations

from essg_sim_bridge.shapes.parts import Context, Parts, _along, _clamp, _long_axis


def fridge(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A fridge: a body with freezer and fridge doors and a handle on each."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2 - 0.04, -L / 2, L / 2, b, t, 1)
    split = b + 0.62 * U
    p.box(F / 2 - 0.04, F / 2 - 0.005, -L / 2 + 0.005, L / 2 - 0.005, b + 0.005, split - 0.008, 0)
    p.box(F / 2 - 0.04, F / 2 - 0.005, -L / 2 + 0.005, L / 2 - 0.005, split + 0.008, t - 0.005, 0)
    hy = L / 2 - 0.08 if ctx.rng.random() < 0.5 else -L / 2 + 0.08
    p.box(F / 2 - 0.005, F / 2, hy - 0.012, hy + 0.012, split - 0.35, split - 0.05, 2)
    p.box(F / 2 - 0.005, F / 2, hy - 0.012, hy + 0.012, split + 0.05, split + 0.25, 2)


def microwave(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A microwave: a box with a door window, a control panel and a handle."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2 - 0.01, -L / 2, L / 2, b, t, 0)
    p.box(F / 2 - 0.01, F / 2, -L / 2 + 0.03, L / 2 * 0.3, b + 0.04, t - 0.04, 1)
    p.box(F / 2 - 0.01, F / 2, L / 2 * 0.4, L / 2 - 0.02, b + 0.04, t - 0.04, 2)
    p.cbox(F / 2, L / 2 * 0.33, 0, 0.01, 0.015, 0.5 * U, 0)


def toaster(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A toaster: a body with two slots along its long side and a lever."""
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


def coffee_machine(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A coffee machine: a base, a back column and a head over a carafe."""
    b, t = -U / 2, U / 2
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.12 * U, 0)
    p.box(-F / 2, -F / 2 + 0.45 * F, -L / 2, L / 2, b, t, 0)
    p.box(-F / 2, F / 2, -L / 2, L / 2, t - 0.25 * U, t, 0)
    p.frustum(0.2 * F, 0, b + 0.12 * U, t - 0.3 * U, 0.22 * min(F, L), 0.16 * min(F, L), 1)
    p.cbox(F / 2 - 0.005, 0, t - 0.12 * U, 0.01, 0.3 * L, 0.05 * U, 2)


def screen(p: Parts, F: float, L: float, U: float, ctx: Context, *, stand_ok: bool = True) -> None:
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


def television(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A television: a screen panel, on a stand if it is tall."""
    screen(p, F, L, U, ctx)


def desktop(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A desktop monitor: a screen panel, on a stand if it is tall."""
    screen(p, F, L, U, ctx)


def laptop(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A laptop: a base with a keyboard and an open lid with its screen, or closed."""
    b, t = -U / 2, U / 2
    base = min(0.02, 0.3 * U)
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + base, 0)
    if U < 0.06:  # closed
        p.box(-F / 2 + 0.002, F / 2 - 0.002, -L / 2 + 0.002, L / 2 - 0.002, b + base, t, 2)
        return
    p.box(-F / 2 + 0.04, F / 2 - 0.03, -L / 2 + 0.02, L / 2 - 0.02, b + base, b + base + 0.002, 1)
    p.box(-F / 2, -F / 2 + 0.012, -L / 2, L / 2, b + base, t, 0)
    p.box(-F / 2 + 0.012, -F / 2 + 0.015, -L / 2 + 0.015, L / 2 - 0.015, b + base + 0.015, t - 0.015, 1)
