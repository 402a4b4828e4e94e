"""Furniture builders: tables, desks, seating, beds, cabinets, drawers, dressers, shelves and counter tops."""
from __future__ import annotations

import math

import numpy as np

from essg_sim_bridge.layout import counter_pieces
from essg_sim_bridge.shapes.parts import Context, Parts, _along, _clamp, _long_axis


def table(p: Parts, F: float, L: float, U: float, ctx: Context, *, shelf: bool = False,
          round_ok: bool = True) -> None:
    """A table: a top on four legs or on two panel ends, or a round top on a pedestal; ``shelf`` adds a low shelf."""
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


def coffee_table(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A coffee table: a table with a low shelf."""
    table(p, F, L, U, ctx, shelf=True)


def desk(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A desk: a top over a drawer pedestal and a side panel, or an L-shaped top over each counter piece."""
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


def side_table(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A side table: a table with a shelf, or a drawer cabinet on short legs."""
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


def chair(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A chair: a seat on four legs, with a solid back or with posts and rails."""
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


def stool(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A stool: a round seat on four legs joined by cross rails."""
    b, t = -U / 2, U / 2
    p.cyl(0, 0, t - 0.05, t, F / 2, L / 2, 1, n=16)
    lw = _clamp(0.08 * min(F, L), 0.02, 0.04)
    for k in range(4):
        a = math.pi / 4 + k * math.pi / 2
        cx, cy = 0.33 * F * math.cos(a), 0.33 * L * math.sin(a)
        p.cbox(cx, cy, (b + t - 0.05) / 2, lw, lw, U - 0.05, 0)
    p.box(-0.3 * F, 0.3 * F, -lw / 2, lw / 2, b + 0.3 * U, b + 0.3 * U + lw, 0)
    p.box(-lw / 2, lw / 2, -0.3 * L, 0.3 * L, b + 0.3 * U, b + 0.3 * U + lw, 0)


def upholstered(p: Parts, F: float, L: float, U: float, ctx: Context, *, cushions: int = 1) -> None:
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


def armchair(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """An armchair: one seat cushion between two arms."""
    upholstered(p, F, L, U, ctx, cushions=1)


def sofa(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A sofa: one to four seat cushions (about one per 0.7 m) between two arms."""
    upholstered(p, F, L, U, ctx, cushions=max(1, min(4, int(round(L / 0.7)))))


def ottoman(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """An ottoman or footstool: a padded drum, or a padded box on short legs."""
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


def bed(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A bed: a frame on feet, a mattress, a pillow band, a headboard and sometimes a footboard."""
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


def dog_bed(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A dog bed: a cushion inside four raised bolsters."""
    b, t = -U / 2, U / 2
    r = _clamp(0.15 * min(F, L), 0.05, 0.15)
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + 0.4 * U, 1)
    for sx in (-1, 1):
        p.box(sx * F / 2 - (r if sx > 0 else 0), sx * F / 2 + (0 if sx > 0 else r), -L / 2, L / 2, b, t, 0)
        p.box(-F / 2 + r, F / 2 - r, sx * L / 2 - (r if sx > 0 else 0), sx * L / 2 + (0 if sx > 0 else r), b, t, 0)


def cabinet(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A cabinet: a carcass with one or two doors and handles (at the bottom on wall cabinets)."""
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


def drawer(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A drawer: a box with a front panel and a handle."""
    b, t = -U / 2, U / 2
    front = _clamp(0.06 * F, 0.005, 0.02)
    p.box(-F / 2, F / 2 - front, -L / 2, L / 2, b, t, 1)
    p.box(F / 2 - front, F / 2, -L / 2 + 0.006, L / 2 - 0.006, b + 0.006, t - 0.006, 0)
    p.cbox(F / 2, 0, 0.0, min(0.015, F * 0.4), min(0.16, 0.4 * L), min(0.02, 0.3 * U), 2)


def dresser(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A dresser: a carcass on legs, a top and a grid of drawer fronts with handles."""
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


def tv_stand(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A TV stand: an open box with a back, a middle shelf and a divider."""
    b, t = -U / 2, U / 2
    th = 0.03
    p.box(-F / 2, F / 2, -L / 2, L / 2, t - th, t, 0)
    p.box(-F / 2, F / 2, -L / 2, L / 2, b, b + th, 0)
    for sy in (-1, 1):
        p.box(-F / 2, F / 2, sy * L / 2 - th / 2 - sy * th / 2, sy * L / 2 + th / 2 - sy * th / 2, b, t, 0)
    p.box(-F / 2, -F / 2 + 0.01, -L / 2, L / 2, b, t, 1)
    p.box(-F / 2, F / 2 - 0.02, -L / 2, L / 2, b + U / 2 - th / 2, b + U / 2 + th / 2, 0)
    p.box(-F / 2, F / 2 - 0.02, -th / 2, th / 2, b, t, 0)


def shelving_unit(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A shelving unit: sides, back and top, with boards unless its Shelf objects draw them."""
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


def shelf(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A shelf: one board at the bottom of its box."""
    th = min(U, 0.03)
    p.box(-F / 2, F / 2, -L / 2, L / 2, -U / 2, -U / 2 + th, 0)


def counter_top(p: Parts, F: float, L: float, U: float, ctx: Context) -> None:
    """A counter top: a slab on each counter piece around its holes, over the body if the box holds it."""
    for piece in counter_pieces(ctx.scene, ctx.obj, holes=True):
        lo, hi = piece.corners().min(axis=0), piece.corners().max(axis=0)
        corners = ctx.to_local(np.array([lo, hi]))
        a, c = corners.min(axis=0), corners.max(axis=0)
        if U > 0.15:  # the metadata box holds the counter's body too
            p.box(a[0] + 0.02, c[0] - 0.02, a[1] + 0.02, c[1] - 0.02, a[2], c[2] - 0.04, 1)
            p.box(a[0], c[0], a[1], c[1], c[2] - 0.04, c[2], 0)
        else:
            p.box(a[0], c[0], a[1], c[1], a[2], c[2], 0)
