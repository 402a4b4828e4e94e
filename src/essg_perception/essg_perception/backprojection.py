"""Back-projection of instance masks with metric depth into map-frame point clouds, cleaned and boxed.

Pinhole model with OpenCV's pixel convention (pixel (u, v) has its centre at integer
coordinates): a pixel with depth z along the optical axis is at
``((u - cx) z / fx, (v - cy) z / fy, z)`` in the optical frame, then ``R p + t`` in the map.
"""
from __future__ import annotations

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


def erode(mask: np.ndarray, pixels: int) -> np.ndarray:
    """Binary erosion by a (2p+1)^2 square, in numpy (no scipy call per object)."""
    out = mask.copy()
    for _ in range(pixels):
        core = out.copy()
        core[1:, :] &= out[:-1, :]
        core[:-1, :] &= out[1:, :]
        core[:, 1:] &= out[:, :-1]
        core[:, :-1] &= out[:, 1:]
        out = core
    return out


def mask_window(mask: np.ndarray) -> tuple[slice, slice] | None:
    """The bounding box of a mask's pixels as (rows, cols) slices; None when it has none."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        return None
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def backproject(frame: Frame, mask: np.ndarray, params: CloudParams = CloudParams(),
                rays: np.ndarray | None = None, window: tuple[slice, slice] | None = None) -> np.ndarray:
    """Map-frame (N, 3) points of the valid-depth pixels of ``mask``, before cleaning; ``window``: the
    mask's bounding box when known (mask_window)."""
    # work on the mask's bounding box only: objects are small against the frame
    window = window or mask_window(mask)
    if window is None:
        return np.zeros((0, 3))
    crop = mask[window]
    if params.erode_pixels and crop.sum() >= params.min_erode_area:
        crop = erode(np.pad(crop, 1), params.erode_pixels)[1:-1, 1:-1]
    depth = frame.depth[window]
    with np.errstate(invalid='ignore'):   # NaN depth: not a point
        crop = crop & (depth > 0) & (depth < params.max_depth)   # (NaN and inf fail one of them)
    if rays is None:
        rays = pixel_rays(frame.K, frame.shape)
    cam = rays[window][crop] * depth[crop][:, None]   # one gather of the object's valid pixels
    return cam @ frame.rotation.T + frame.position


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point (the mean) per occupied voxel; deterministic (sorted voxel order)."""
    if len(points) == 0 or voxel <= 0:
        return points
    cells = np.floor(points / voxel).astype(np.int64)
    # per column: numpy reduces an (N, 3) array along axis 0 14x slower than its three columns one by one
    cells -= np.array([column.min() for column in cells.T])
    dims = np.array([column.max() for column in cells.T]) + 1
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]  # one int per voxel: fast unique
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    sums = np.zeros((len(counts), 3))
    for axis in range(3):
        sums[:, axis] = np.bincount(inverse, weights=points[:, axis], minlength=len(counts))
    return sums / counts[:, None]


def remove_outliers(points: np.ndarray, camera: np.ndarray, params: CloudParams = CloudParams()) -> np.ndarray:
    """Drop points whose distance from the camera is far from the object's median distance.

    Mask bleed and flying pixels put points far behind or in front of the object; a robust
    spread (MAD) around the median range catches them without hurting thin or deep objects.
    """
    if len(points) < 3:
        return points
    dist = np.linalg.norm(points - camera, axis=1)
    med = np.median(dist)
    mad = np.median(np.abs(dist - med))
    keep = np.abs(dist - med) <= max(params.outlier_mad * 1.4826 * mad, params.outlier_min_spread)
    return points[keep]


def robust_box(points: np.ndarray, percentile: float = 1.0) -> Box3D:
    """Axis-aligned box of the points, ignoring the extreme ``percentile`` per side and axis."""
    if percentile > 0 and len(points) >= 20:
        lo, hi = np.percentile(points, [percentile, 100 - percentile], axis=0)
    else:
        lo, hi = points.min(axis=0), points.max(axis=0)
    return Box3D.from_min_max(lo, hi)


def object_cloud(frame: Frame, mask: np.ndarray, params: CloudParams = CloudParams(),
                 rays: np.ndarray | None = None, window: tuple[slice, slice] | None = None) -> np.ndarray:
    """The cleaned, downsampled map-frame cloud of one instance (may be empty); ``window`` as backproject."""
    points = backproject(frame, mask, params, rays, window)
    # downsample first: the robust statistics then run on hundreds of points, not thousands
    points = voxel_downsample(points, params.voxel_size)
    points = remove_outliers(points, frame.position, params)
    return points if len(points) >= params.min_points else np.zeros((0, 3))
