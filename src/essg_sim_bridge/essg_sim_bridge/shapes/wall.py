"""Builders of flat things on walls: windows, paintings, mirrors, posters, blinds, curtains, shower panels, holders."""
from __future__ import annotations

from essg_sim_bridge.shapes.parts import Context, Parts


def _wall_frame(F: float, L: float, U: float) -> tuple[int, int]:
    """(thin axis, width axis) of a flat thing on a wall: thin across it, width along it."""
    thin = 0 if F <= L else 1
    return thin, 1 - thin


def _panel(p: Parts, F: float, L: float, U: float, thin: int, d0: float, d1: float, w0: float, w1: float,
           z0: float, z1: float, slot: int) -> None:
    """A box spanning [d0, d1] across the wall (the ``thin`` axis) and [w0, w1] along it."""
    if thin == 0:
        p.box(d0, d1, w0, w1, z0, z1, slot)
    else:
        p.box(w0, w1, d0, d1, z0, z1, slot)


def framed(p: Parts, F: float, L: float, U: float, ctx: Context, *, border: float = 0.05,
           mullions: bool = False, sill: bool = False) -> None:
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


def window(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A window: a frame with mullions and a sill."""
    framed(p, F, L, U, ctx, border=0.06, mullions=True, sill=True)


def painting(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A painting: a frame around a canvas."""
    framed(p, F, L, U, ctx, border=0.05)


def mirror(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A mirror: a thin frame around the glass."""
    framed(p, F, L, U, ctx, border=0.03)


def poster(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A poster: one flat panel."""
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, W / 2, -U / 2, U / 2, 0)


def blinds(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """Blinds: a head rail over horizontal slats."""
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, W / 2, t - 0.04, t, 1)
    n = max(2, int((U - 0.04) / 0.05))
    for k in range(n):
        z = b + k * (U - 0.04) / n
        _panel(p, F, L, U, thin, -D / 2 * 0.9, D / 2 * 0.9, -W / 2 + 0.01, W / 2 - 0.01, z, z + 0.035, 0)


def curtains(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """Curtains or a shower curtain: staggered folds under a rail."""
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    n = max(2, int(W / 0.12))
    w = W / n
    for k in range(n):
        off = (D / 4) * (1 if k % 2 else -1)
        _panel(p, F, L, U, thin, off - D / 4, off + D / 4, -W / 2 + k * w, -W / 2 + (k + 1) * w, b, t - 0.04, 0)
    _panel(p, F, L, U, thin, -0.015, 0.015, -W / 2, W / 2, t - 0.04, t, 1)


def shower_door(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A shower door: a frame around a glass panel, with a handle."""
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, -W / 2 + 0.03, b, t, 1)
    _panel(p, F, L, U, thin, -D / 2, D / 2, W / 2 - 0.03, W / 2, b, t, 1)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, W / 2, t - 0.03, t, 1)
    _panel(p, F, L, U, thin, -0.005, 0.005, -W / 2 + 0.03, W / 2 - 0.03, b, t - 0.03, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, W / 2 - 0.1, W / 2 - 0.08, -0.15, 0.15, 2)


def shower_glass(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A shower glass: a pane with an edge profile."""
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    _panel(p, F, L, U, thin, -min(D, 0.01) / 2, min(D, 0.01) / 2, -W / 2, W / 2, -U / 2, U / 2, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, -W / 2 + 0.02, -U / 2, U / 2, 1)


def light_switch(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A light switch: a wall plate with a toggle."""
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    _panel(p, F, L, U, thin, -D / 2, D / 2 * 0.3, -W / 2, W / 2, -U / 2, U / 2, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 6, W / 6, -U / 6, U / 6, 1)


def towel_holder(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A towel holder: a bar between two brackets."""
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    b, t = -U / 2, U / 2
    bar = min(0.02, U * 0.6)
    _panel(p, F, L, U, thin, -D / 2 * 0.2, D / 2, -W / 2 + 0.03, W / 2 - 0.03, t - bar, t, 0)
    for s in (-1, 1):
        _panel(p, F, L, U, thin, -D / 2, D / 2, s * W / 2 - 0.03 * (s > 0), s * W / 2 + 0.03 * (s < 0),
               b, t, 0)


def hand_towel_holder(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A hand towel holder: a wall mount, an arm and a bar."""
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    t = U / 2
    _panel(p, F, L, U, thin, -D / 2, -D / 2 + 0.015, -0.02, 0.02, t - 0.06, t, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -0.01, 0.01, t - 0.03, t - 0.01, 0)
    _panel(p, F, L, U, thin, D / 2 - 0.015, D / 2, -W / 2, W / 2, t - 0.03, t - 0.01, 0)


def tp_hanger(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A toilet paper hanger: a wall plate with a spindle."""
    thin, _ = _wall_frame(F, L, U)
    D, W = (F, L) if thin == 0 else (L, F)
    _panel(p, F, L, U, thin, -D / 2, -D / 2 + 0.015, -W / 2 * 0.4, W / 2 * 0.4, -U / 2, U / 2, 0)
    _panel(p, F, L, U, thin, -D / 2, D / 2, -W / 2, W / 2, -0.008, 0.008, 0)
