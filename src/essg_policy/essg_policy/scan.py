"""A depth image reduced to a horizontal obstacle scan: the frontier baseline's sensor.

For each of ``n_bins`` bearings across the horizontal field of view, the scan holds the
horizontal distance to the nearest obstacle point (a point between ``min_height`` and
``max_height`` above the floor: furniture, walls), or ``inf`` when the bearing shows none
within ``max_range``. The policy node computes it from each frame; the viewpoint cache
stores it, so offline episodes see exactly what the node would.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ScanParams:
    """How a depth image becomes an obstacle scan: bins, obstacle heights, range (metres), pixel stride."""

    n_bins: int = 60
    min_height: float = 0.15     # m above the floor; lower points are floor or rugs
    max_height: float = 1.8      # m; the agent is not taller
    max_range: float = 6.0       # m
    stride: int = 2              # use every stride-th pixel (a scan does not need all)


def bin_bearings(K: np.ndarray, width: int, n_bins: int) -> np.ndarray:
    """Bearing (radians, positive = left of the optical axis) of each bin's centre."""
    half = np.arctan2(width / 2, K[0, 0])
    edges = np.linspace(half, -half, n_bins + 1)
    return (edges[:-1] + edges[1:]) / 2


def depth_to_scan(depth: np.ndarray, K: np.ndarray, rotation: np.ndarray, camera_height: float,
                  params: ScanParams = ScanParams()) -> np.ndarray:
    """(n_bins,) obstacle ranges; ``rotation`` maps optical to map axes (only its pitch matters)."""
    s = params.stride
    d = depth[::s, ::s]
    h, w = d.shape
    u, v = np.meshgrid(np.arange(w) * s, np.arange(h) * s)
    ok = np.isfinite(d) & (d > 0)
    z = d[ok]
    cam = np.stack([(u[ok] - K[0, 2]) / K[0, 0] * z, (v[ok] - K[1, 2]) / K[1, 1] * z, z], axis=1)
    world = cam @ rotation.T                       # map-aligned offsets from the camera
    height = camera_height + world[:, 2]
    forward = rotation[:, 2].copy()
    forward[2] = 0
    forward /= max(np.linalg.norm(forward), 1e-9)
    left = np.array([-forward[1], forward[0], 0.0])
    x, y = world @ forward, world @ left
    rng = np.hypot(x, y)
    bearing = np.arctan2(y, x)
    obstacle = (height > params.min_height) & (height < params.max_height) & (rng < params.max_range)
    half = np.arctan2(depth.shape[1] / 2, K[0, 0])
    index = np.clip(((half - bearing) / (2 * half) * params.n_bins).astype(int), 0, params.n_bins - 1)
    scan = np.full(params.n_bins, np.inf)
    np.minimum.at(scan, index[obstacle], rng[obstacle])
    return scan.astype(np.float32)
