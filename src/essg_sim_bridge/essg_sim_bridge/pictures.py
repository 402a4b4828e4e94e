"""Pictures of scenes: a top-down map (floor, walls, object footprints, navigable grid, trajectory).

``draw_topdown`` draws on a matplotlib Axes so that other parts (the graph overlay, the demo)
compose on it; ``save_png`` writes an array image. Map frame: x to the right, y up.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from essg_sim_bridge.appearance import instance_appearance
from essg_sim_bridge.errors import EssgSimBridgeError
from essg_sim_bridge.layout import footprint_boxes, stove_bodies
from essg_sim_bridge.scenes import Scene

_FURNITURE_EDGE = (0.15, 0.15, 0.15)


class PictureError(EssgSimBridgeError):
    """A picture cannot be drawn or written."""


def object_colour(scene: Scene, index: int) -> tuple[float, float, float]:
    """The instance's main colour in the renderer (RGB in [0, 1])."""
    obj = scene.objects[index - 1]
    return tuple(float(c) for c in instance_appearance(scene.name, obj.object_id, obj.label).colours[0])


def draw_topdown(ax, scene: Scene, *, grid=None, trajectory: Sequence | None = None, objects: bool = True,
                 labels: bool = True, viewpoint=None, fov_deg: float = 90.0, min_label_area: float = 0.12):
    """Draw ``scene`` seen from above on ``ax``.

    ``grid``: a NavGrid whose reachable cells are drawn as dots; ``trajectory``: viewpoints
    (ix, iy, heading) joined by a line with arrows; ``viewpoint``: one camera drawn with its
    field of view. Objects are drawn low to high, so a cup stays visible on its table;
    ``labels`` names the objects whose footprint is at least ``min_label_area`` m^2.
    """
    from matplotlib.patches import Polygon, Rectangle  # noqa: PLC0415  heavy: matplotlib

    xmin, ymin, xmax, ymax = scene.extent
    if scene.rooms:   # a house: its rooms' floors, named, and its walls with their openings
        _draw_house(ax, scene)
    else:
        ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, facecolor=(0.93, 0.91, 0.86),
                               edgecolor=(0.2, 0.2, 0.2), linewidth=3, zorder=0))
    for stove in stove_bodies(scene):  # structure under free-standing burners
        ax.add_patch(Polygon(stove.footprint(), closed=True, facecolor=(0.45, 0.45, 0.47), edgecolor=_FURNITURE_EDGE,
                             linewidth=0.5, zorder=0.9))
    if objects:
        order = sorted(scene.objects, key=lambda o: (o.box.max[2], -o.box.size[0] * o.box.size[1]))
        for z, obj in enumerate(order):
            colour = object_colour(scene, obj.index)
            for piece in footprint_boxes(scene, obj):  # an L-shaped counter or window: its pieces
                ax.add_patch(Polygon(piece.footprint(), closed=True, facecolor=colour, edgecolor=_FURNITURE_EDGE,
                                     linewidth=0.5, alpha=0.9, zorder=1 + z * 0.01))
        if labels:
            for obj in scene.objects:
                area = obj.oriented.size[0] * obj.oriented.size[1]
                if area >= min_label_area:
                    ax.text(obj.box.center[0], obj.box.center[1], obj.label, fontsize=5, ha='center',
                            va='center', zorder=3, color='black',
                            bbox=dict(boxstyle='round,pad=0.1', facecolor='white', alpha=0.6, linewidth=0))
    if grid is not None:
        g = grid.config.grid
        cells = np.array(sorted(grid.cells), float) * g
        ax.scatter(cells[:, 0], cells[:, 1], s=4, c=[(0.1, 0.45, 0.9)], zorder=4, linewidths=0)
    if trajectory:
        _draw_trajectory(ax, trajectory, grid.config.grid if grid is not None else 0.25)
    if viewpoint is not None:
        _draw_camera(ax, viewpoint, grid.config.grid if grid is not None else 0.25, fov_deg)
    ax.set_xlim(xmin - 0.3, xmax + 0.3)
    ax.set_ylim(ymin - 0.3, ymax + 0.3)
    ax.set_aspect('equal')
    ax.set_xlabel('map x (m)')
    ax.set_ylabel('map y (m)')
    ax.set_title(f'{scene.name} ({scene.room_type}, {len(scene.objects)} objects)', fontsize=9)
    return ax


_ROOM_FLOORS = {'kitchen': (0.93, 0.90, 0.80), 'living_room': (0.90, 0.93, 0.86), 'bedroom': (0.88, 0.90, 0.95),
                'bathroom': (0.86, 0.94, 0.95)}


def _draw_house(ax, scene: Scene) -> None:
    from matplotlib.patches import Polygon, Rectangle  # noqa: PLC0415  heavy: matplotlib

    for room in scene.rooms:
        ax.add_patch(Polygon(room.polygon, closed=True, facecolor=_ROOM_FLOORS.get(room.room_type, (0.92, 0.92, 0.9)),
                             edgecolor='none', zorder=0))
        x0, y0, x1, y1 = room.bounds
        ax.text((x0 + x1) / 2, y1 - 0.25, room.room_type.replace('_', ' '), fontsize=6, ha='center', va='top',
                style='italic', color=(0.3, 0.3, 0.3), zorder=0.5)
    for lo, hi in scene.floor_walls():   # door holes stay open
        ax.add_patch(Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], facecolor=(0.2, 0.2, 0.2),
                               edgecolor='none', zorder=0.8))


def _draw_trajectory(ax, trajectory: Iterable, grid: float) -> None:
    pts = np.array([[v[0] * grid, v[1] * grid] for v in trajectory])
    ax.plot(pts[:, 0], pts[:, 1], '-', color=(0.85, 0.1, 0.1), linewidth=1.5, zorder=5)
    for v in trajectory:
        yaw = v[2] * math.pi / 2
        ax.arrow(v[0] * grid, v[1] * grid, 0.15 * math.cos(yaw), 0.15 * math.sin(yaw), head_width=0.06,
                 color=(0.85, 0.1, 0.1), zorder=6, length_includes_head=True)


def _draw_camera(ax, vp, grid: float, fov_deg: float) -> None:
    from matplotlib.patches import Wedge  # noqa: PLC0415  heavy: matplotlib
    x, y, yaw = vp[0] * grid, vp[1] * grid, math.degrees(vp[2] * math.pi / 2)
    ax.add_patch(Wedge((x, y), 1.2, yaw - fov_deg / 2, yaw + fov_deg / 2, facecolor=(1.0, 0.8, 0.1),
                       alpha=0.35, zorder=5))
    ax.plot([x], [y], 'o', color=(0.9, 0.5, 0.0), markersize=5, zorder=6)


def topdown_figure(scene: Scene, *, grid=None, trajectory=None, viewpoint=None, fov_deg: float = 90.0,
                   size: float = 7.0):
    """A matplotlib Figure holding the top-down map (Agg backend: no display needed)."""
    from matplotlib.figure import Figure  # noqa: PLC0415  heavy: matplotlib
    xmin, ymin, xmax, ymax = scene.extent
    aspect = (ymax - ymin + 0.6) / max(xmax - xmin + 0.6, 1e-3)
    fig = Figure(figsize=(size, max(3.0, size * aspect)), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    draw_topdown(ax, scene, grid=grid, trajectory=trajectory, viewpoint=viewpoint, fov_deg=fov_deg)
    fig.tight_layout()
    return fig


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an (H, W, 3) uint8 image as PNG."""
    from matplotlib.image import imsave  # noqa: PLC0415  heavy: matplotlib
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise PictureError(f'expected an (H, W, 3) uint8 image, got {image.shape} {image.dtype}')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imsave(path, image)
    return path


def depth_picture(depth: np.ndarray, max_depth: float | None = None) -> np.ndarray:
    """An RGB picture of a depth image (viridis, near dark; NaN black)."""
    from matplotlib import colormaps  # noqa: PLC0415  heavy: matplotlib
    d = np.asarray(depth, float)
    finite = np.isfinite(d)
    top = max_depth or (float(np.nanmax(d)) if finite.any() else 1.0)
    rgb = colormaps['viridis'](np.clip(np.where(finite, d, 0) / max(top, 1e-6), 0, 1))[..., :3]
    rgb[~finite] = 0.0
    return (rgb * 255).round().astype(np.uint8)


def instance_picture(instances: np.ndarray) -> np.ndarray:
    """An RGB picture of an instance image: a distinct colour per id, black where 0."""
    ids = np.asarray(instances).astype(np.uint32)
    # golden-ratio hues spread neighbouring ids far apart; fixed, so pictures compare across frames
    hue = (ids * 0.618033988749895) % 1.0
    sat = 0.55 + 0.45 * ((ids * 0.37) % 1.0)
    val = 0.65 + 0.35 * ((ids * 0.71) % 1.0)
    from matplotlib.colors import hsv_to_rgb  # noqa: PLC0415  heavy: matplotlib
    rgb = hsv_to_rgb(np.stack([hue, sat, val], axis=-1))
    rgb[ids == 0] = 0.0
    return (rgb * 255).round().astype(np.uint8)
