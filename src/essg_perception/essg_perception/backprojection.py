"""Back-projection of instance masks with metric depth into map-frame point clouds, cleaned and boxed.

Pinhole model with OpenCV's pixel convention (pixel (u, v) has its centre at integer
coordinates): a pixel with depth z along the optical axis is at
``((u - cx) z / fx, (v - cy) z / fy, z)`` in the optical frame, then ``R p + t`` in the map.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from essg_graph.scene_graph import Box3D
from essg_perception.frame import Frame


@dataclass(frozen=True)
class CloudParams:
    """How an instance mask becomes an object point cloud (docs/perception.md)."""

    voxel_size: float = 0.03      # m; voxel grid for downsampling (one point per occupied voxel)
    max_depth: float = 10.0       # m; returns beyond are dropped (no iTHOR room is that deep)
    erode_pixels: int = 1         # mask erosion before projection: drops mixed/flying edge pixels
    min_erode_area: int = 200     # only masks with at least this many pixels are eroded
    outlier_mad: float = 4.0      # drop points farther than this many MADs from the median depth ...
    outlier_min_spread: float = 0.25   # ... but never closer than this (m): thin objects stay whole
    min_points: int = 5           # fewer points than this after cleaning: no object
    box_percentile: float = 1.0   # robust box: percentiles [p, 100 - p] of the points per axis


def pixel_rays(K: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) optical-frame directions with z = 1 for every pixel."""
    h, w = shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)


def erode(mask: np.ndarray, pixels: int, outside: bool = True) -> np.ndarray:
    """Binary erosion by the 4-neighbourhood, ``pixels`` times, in numpy (no scipy call per object);
    ``outside=False``: what lies beyond the array counts as background (its edge erodes too)."""
    out = mask.copy()
    for _ in range(pixels):
        core = out.copy()
        core[1:, :] &= out[:-1, :]
        core[:-1, :] &= out[1:, :]
        core[:, 1:] &= out[:, :-1]
        core[:, :-1] &= out[:, 1:]
        if not outside:
            core[[0, -1], :] = False
            core[:, [0, -1]] = False
        out = core
    return out


def mask_window(mask: np.ndarray) -> tuple[slice, slice] | None:
    """The bounding box of a mask's pixels as (rows, cols) slices; None when it has none."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        return None
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


Window = tuple[slice, slice]


def _valid_depth(frame: Frame, params: CloudParams) -> np.ndarray:
    with np.errstate(invalid='ignore'):   # NaN depth: not a point (NaN and inf fail one of the tests)
        return (frame.depth > 0) & (frame.depth < params.max_depth)


def _mask_pixels(mask: np.ndarray, window: Window | None, valid: np.ndarray, params: CloudParams) -> np.ndarray:
    """Flat indices (raster order) of the mask's pixels with valid depth, after erosion."""
    # work on the mask's bounding box only: objects are small against the frame
    window = window or mask_window(mask)
    if window is None:
        return np.zeros(0, np.intp)
    crop = mask[window]
    if params.erode_pixels and crop.sum() >= params.min_erode_area:
        crop = erode(crop, params.erode_pixels, outside=False)   # the window holds all of the mask
    rows, cols = np.nonzero(crop & valid[window])
    return (rows + window[0].start) * mask.shape[1] + (cols + window[1].start)


def _project(frame: Frame, pixels: np.ndarray, rays: np.ndarray | None) -> np.ndarray:
    """Map-frame (N, 3) points of flat pixel indices."""
    if rays is None:
        rays = pixel_rays(frame.K, frame.shape)
    cam = np.take(rays.reshape(-1, 3), pixels, axis=0)     # np.take: a sixth of the time of [pixels]
    cam *= np.take(frame.depth.reshape(-1), pixels)[:, None]
    points = cam @ frame.rotation.T
    points += frame.position
    return points


def backproject(frame: Frame, mask: np.ndarray, params: CloudParams = CloudParams(),
                rays: np.ndarray | None = None, window: Window | None = None) -> np.ndarray:
    """Map-frame (N, 3) points of the valid-depth pixels of ``mask``, before cleaning; ``window``: the
    mask's bounding box when known (mask_window)."""
    return _project(frame, _mask_pixels(mask, window, _valid_depth(frame, params), params), rays)


def _group_starts(counts: np.ndarray) -> np.ndarray:
    starts = np.zeros(len(counts), np.int64)
    np.cumsum(counts[:-1], out=starts[1:])
    return starts


def voxel_means(points: np.ndarray, counts: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """One point (the mean) per occupied voxel of each group of rows of ``points`` (group i: ``counts[i]``
    rows, none empty), in each group's sorted voxel order; the means and their count per group.

    Every group is its own voxel grid, from its own minimum cell; the groups' keys are laid end to
    end, so one unique and one bincount per axis serve them all, and each voxel sums its points in
    their order, as it would alone.
    """
    if len(points) == 0 or voxel <= 0:
        return points, counts
    cells = np.floor(points / voxel).astype(np.int64).T.copy()    # (3, N): row reductions are fast
    starts = _group_starts(counts)
    lo = np.minimum.reduceat(cells, starts, axis=1)
    dims = np.maximum.reduceat(cells, starts, axis=1) - lo + 1
    cells -= np.repeat(lo, counts, axis=1)
    d1, d2 = (np.repeat(dims[k], counts) for k in (1, 2))
    keys = (cells[0] * d1 + cells[1]) * d2 + cells[2]             # one int per voxel within its group
    volume = dims[0] * dims[1] * dims[2]
    keys += np.repeat(_group_starts(volume), counts)              # groups end to end, in their order
    unique, inverse, sizes = _unique_inverse(keys)
    sums = np.empty((len(sizes), 3))
    for axis in range(3):
        sums[:, axis] = np.bincount(inverse, weights=points[:, axis], minlength=len(sizes))
    group_ends = np.cumsum(volume)
    per_group = np.diff(np.searchsorted(unique, group_ends), prepend=0)
    return sums / sizes[:, None], per_group


def _unique_inverse(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(keys, return_inverse=True, return_counts=True)`` by numpy's stable (radix) argsort:
    a quarter of its time."""
    order = np.argsort(keys, kind='stable')
    ordered = keys[order]
    first = np.empty(len(keys), bool)
    first[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
    inverse = np.empty(len(keys), np.intp)
    inverse[order] = np.cumsum(first) - 1
    starts = np.flatnonzero(first)
    return ordered[starts], inverse, np.diff(starts, append=len(keys))


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point (the mean) per occupied voxel; deterministic (sorted voxel order)."""
    return voxel_means(points, np.array([len(points)]), voxel)[0]


def _sorted_groups(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(..., K, max count): each group of the last axis of ``values`` (group i: ``counts[i]`` values, end
    to end) sorted in a row of its own, padded with +inf (one sort of rows instead of a sort per group)."""
    rows = np.full((*values.shape[:-1], len(counts), int(counts.max())), np.inf)
    group = np.repeat(np.arange(len(counts)), counts)
    rows[..., group, np.arange(len(group)) - np.repeat(_group_starts(counts), counts)] = values
    rows.sort(axis=-1)
    return rows


def _group_medians(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """np.median of each group of ``values`` (group i: ``counts[i]`` > 0 values, end to end), the same
    value: the middle one, or the mean of the middle two."""
    rows, k = _sorted_groups(values, counts), np.arange(len(counts))
    upper = counts // 2
    return (rows[k, upper - 1 + counts % 2] + rows[k, upper]) / 2


def outlier_mask(points: np.ndarray, counts: np.ndarray, camera: np.ndarray,
                 params: CloudParams = CloudParams()) -> np.ndarray:
    """Which points to keep: those whose distance from the camera is near their group's median distance.

    Mask bleed and flying pixels put points far behind or in front of the object; a robust
    spread (MAD) around the median range catches them without hurting thin or deep objects.
    Groups of fewer than 3 points are kept whole.
    """
    dist = np.linalg.norm(points - camera, axis=1)
    deviation = np.abs(dist - np.repeat(_group_medians(dist, counts), counts))
    limit = np.maximum(params.outlier_mad * 1.4826 * _group_medians(deviation, counts), params.outlier_min_spread)
    keep = deviation <= np.repeat(limit, counts)
    keep |= np.repeat(counts < 3, counts)
    return keep


def remove_outliers(points: np.ndarray, camera: np.ndarray, params: CloudParams = CloudParams()) -> np.ndarray:
    """The points of one object without its outliers (outlier_mask)."""
    if len(points) < 3:
        return points
    return points[outlier_mask(points, np.array([len(points)]), camera, params)]


def _lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """numpy's linear interpolation of quantiles, in its arithmetic: from below under t = 0.5, from above after."""
    diff = b - a
    out = a + diff * t
    np.subtract(b, diff * (1 - t), out=out, where=t >= 0.5)
    return out


def robust_bounds(points: np.ndarray, counts: np.ndarray, percentile: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) min and max corners of each group of rows of ``points`` (counts > 0), ignoring the extreme
    ``percentile`` per side and axis: np.percentile's linear method, value for value; groups of fewer
    than 20 points (or ``percentile`` 0) get their exact extremes."""
    starts = _group_starts(counts)
    lo, hi = np.minimum.reduceat(points, starts, axis=0), np.maximum.reduceat(points, starts, axis=0)
    robust = counts >= 20 if percentile > 0 else np.zeros(len(counts), bool)
    if not robust.any():
        return lo, hi
    q = np.true_divide(np.array([percentile, 100 - percentile]), 100)
    virtual = (counts[:, None] - 1) * q                      # (K, 2), numpy's (n - 1) * q
    below = np.floor(virtual)
    gamma = virtual - below
    first = np.minimum(below.astype(np.int64), counts[:, None] - 1)   # at or past the last: the last
    second = np.minimum(first + 1, counts[:, None] - 1)
    rows = _sorted_groups(points.T, counts)                  # (3, K, max count)
    k = np.arange(len(counts))[:, None]
    corners = _lerp(rows[:, k, first], rows[:, k, second], gamma)     # (3, K, 2)
    lo[robust], hi[robust] = corners[:, robust, 0].T, corners[:, robust, 1].T
    return lo, hi


def robust_box(points: np.ndarray, percentile: float = 1.0) -> Box3D:
    """Axis-aligned box of the points, ignoring the extreme ``percentile`` per side and axis."""
    lo, hi = robust_bounds(points, np.array([len(points)]), percentile)
    return Box3D.from_min_max(lo[0], hi[0])


def robust_boxes(clouds: Sequence[np.ndarray], percentile: float = 1.0) -> list[Box3D]:
    """robust_box of each non-empty (N_i, 3) cloud, in one pass."""
    if not clouds:
        return []
    counts = np.array([len(c) for c in clouds])
    lo, hi = robust_bounds(np.concatenate(clouds), counts, percentile)
    return [Box3D(tuple(c), tuple(s)) for c, s in zip(((lo + hi) / 2).tolist(), (hi - lo).tolist())]


def object_clouds(frame: Frame, masks: Sequence[tuple[np.ndarray, Window | None]],
                  params: CloudParams = CloudParams(), rays: np.ndarray | None = None) -> list[np.ndarray]:
    """The cleaned, downsampled map-frame cloud of each (mask, window) (may be empty), all in one pass.

    Back-projection, voxel means and outlier removal run once on the instances' points laid end to
    end, not once per instance (their fixed costs were most of the time); each cloud is what the
    instance would give alone, bit for bit.
    """
    valid = _valid_depth(frame, params)
    pixels = [_mask_pixels(mask, window, valid, params) for mask, window in masks]
    counts = np.array([len(p) for p in pixels], np.int64)
    clouds = [np.zeros((0, 3))] * len(masks)
    seen = np.flatnonzero(counts)
    if not len(seen):
        return clouds
    points = _project(frame, np.concatenate([pixels[i] for i in seen]), rays)
    # downsample first: the robust statistics then run on hundreds of points, not thousands
    points, counts = voxel_means(points, counts[seen], params.voxel_size)
    keep = outlier_mask(points, counts, frame.position, params)
    points = points[keep]
    counts = np.add.reduceat(keep, _group_starts(counts), dtype=np.int64)
    for i, cloud in zip(seen.tolist(), np.split(points, np.cumsum(counts)[:-1])):
        if len(cloud) >= params.min_points:
            clouds[i] = cloud
    return clouds


def object_cloud(frame: Frame, mask: np.ndarray, params: CloudParams = CloudParams(),
                 rays: np.ndarray | None = None, window: Window | None = None) -> np.ndarray:
    """The cleaned, downsampled map-frame cloud of one instance (may be empty); ``window`` as backproject."""
    return object_clouds(frame, [(mask, window)], params, rays)[0]
