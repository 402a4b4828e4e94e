"""Class-agnostic RGB-D segmentation: surface patches, their features, and learned agglomeration.

Geometry first, as SceneGraphFusion and 3DSSG segment real scans: a frame is cut into surface
patches wherever neighbouring pixels disagree in depth (a jump), meet in a concave crease, or
differ in colour; the patches are then merged, level by level, by a learned same-object
probability of adjacent regions (``merge_regions``), and each merged region is classified
(essg_perception.segment_detector). Pure numpy / scipy; every array is of one frame.

- ``Patches(frame, SegmentParams())``: the over-segmentation, pixel labels 1..n (0: no depth or
  a patch under ``min_patch`` pixels), the adjacency of patches with boundary statistics;
- ``region_features(patches, labels, n)``: (n, REGION_FEATURES) shape, height, normal, colour and
  image statistics of regions 1..n of a label image in the map frame (z up, metres);
- ``shape_features(stats, mapping, n)``: (n, SHAPE_FEATURES) point-spread (covariance eigenvalues,
  linearity, planarity, scattering, axis verticality), hue, texture and brightness of regions;
- ``context_features(patches, mapping, base)``: (n, CONTEXT_FEATURES) what surrounds each region
  (its adjacent regions' heights, sizes, normals and colours, and a supporting surface below it);
- ``pair_features(...)``: features of adjacent regions for the merge model;
- ``merge_regions(patches, probability, threshold, levels)``: union-find agglomeration.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from essg_perception.frame import Frame

REGION_FEATURES = 28
SHAPE_FEATURES = 21
HUE_BINS = 8
CONTEXT_COLUMNS = (1, 5, 6, 7, 8, 9, 13, 15, 16, 17, 18, 23)   # region_features seen around a region
CONTEXT_FEATURES = 2 * len(CONTEXT_COLUMNS) + 5
PAIR_FEATURES = 22   # pair_features' columns, the merge level included
_SUMMED = 27         # PatchStats: the per-pixel quantities summed per patch


@dataclass(frozen=True)
class SegmentParams:
    """Where the over-segmentation cuts between neighbouring pixels (docs/sggen.md)."""

    jump_abs: float = 0.03       # m: a depth jump larger than this ...
    jump_rel: float = 0.02       # ... and than this fraction of the nearer depth separates surfaces
    crease_deg: float = 25.0     # normals turning by more than this in a concave crease separate surfaces
    colour: float = 25.0         # summed |RGB| difference (3 x 3 median) that separates surfaces
    min_patch: int = 10          # pixels: smaller patches are dropped (label 0)


def camera_planes(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(3, H, W) float32 optical-frame coordinates x, y, z of a depth image (NaN where depth is NaN)."""
    h, w = depth.shape
    u = ((np.arange(w) - K[0, 2]) / K[0, 0]).astype(np.float32)
    v = ((np.arange(h) - K[1, 2]) / K[1, 1]).astype(np.float32)
    z = depth.astype(np.float32)
    return np.stack([u[None, :] * z, v[:, None] * z, z])


def _smooth_side(forward: np.ndarray, backward: np.ndarray) -> np.ndarray:
    """Per pixel the one-sided difference with the smaller depth change: no normal across a depth jump."""
    f = np.abs(np.nan_to_num(forward[2], nan=np.inf))
    b = np.abs(np.nan_to_num(backward[2], nan=np.inf))
    return np.where(f <= b, forward, backward)


def normal_planes(points: np.ndarray) -> np.ndarray:
    """(3, H, W) unit normals of (3, H, W) optical-frame points (NaN: undefined).

    Each axis uses the one-sided difference on the side of the smaller depth change, so a pixel at
    the edge of an object gets the object's normal, not one bent across the depth discontinuity.
    """
    forward, backward = np.zeros_like(points), np.zeros_like(points)
    forward[:, :, :-1] = backward[:, :, 1:] = points[:, :, 1:] - points[:, :, :-1]
    dx = _smooth_side(forward, backward)
    forward, backward = np.zeros_like(points), np.zeros_like(points)
    forward[:, :-1, :] = backward[:, 1:, :] = points[:, 1:, :] - points[:, :-1, :]
    dy = _smooth_side(forward, backward)
    n = np.stack([dy[1] * dx[2] - dy[2] * dx[1], dy[2] * dx[0] - dy[0] * dx[2], dy[0] * dx[1] - dy[1] * dx[0]])
    with np.errstate(invalid='ignore', divide='ignore'):
        return n / np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel dot product of two (3, ...) plane stacks."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


_NEIGHBOURS = ((np.s_[:, 0:-1], np.s_[:, 1:]),    # right neighbour
               (np.s_[0:-1, :], np.s_[1:, :]))    # neighbour below
LINK_FEATURES = 5   # per boundary link: relative depth jump, jump flag, normal cosine, concave flag, colour difference


class Patches:
    """The surface patches of one frame and their adjacency (``pairs`` with boundary statistics).

    ``xyz``, ``normals``, ``colour``: (3, H * W) map-frame points, map-frame unit normals (0 where
    undefined) and 3 x 3 median-filtered RGB of every pixel; ``depth`` (H * W,); ``labels`` (H, W).
    """

    def __init__(self, frame: Frame, params: SegmentParams | None = None):
        p = params or SegmentParams()
        depth = frame.depth.astype(np.float32)
        h, w = depth.shape
        self.shape = (h, w)
        valid = np.isfinite(depth) & (depth > 0)
        cam = camera_planes(np.where(valid, depth, np.nan), frame.K)
        normals = normal_planes(cam)
        # a 3 x 3 median: texture speckle goes, object borders stay sharp (no ramps of mixed colour)
        colour = cv2.medianBlur(np.ascontiguousarray(frame.rgb, np.uint8), 3).astype(np.float32).transpose(2, 0, 1)
        rotation = frame.rotation.astype(np.float32)
        flat_cam = cam.reshape(3, -1)
        self.xyz = rotation @ flat_cam + frame.position.astype(np.float32)[:, None]
        self.normals = np.nan_to_num(rotation @ normals.reshape(3, -1))
        self.colour = colour.reshape(3, -1)
        self.depth = depth.ravel()
        self.rgb = frame.rgb
        idx = np.arange(h * w).reshape(h, w)
        cos_crease = np.float32(np.cos(np.radians(p.crease_deg)))
        kept, cut_a, cut_b, cut_f = [], [], [], []
        for sa, sb in _NEIGHBOURS:
            za, zb = depth[sa], depth[sb]
            ok = valid[sa] & valid[sb]
            near = np.minimum(za, zb)
            gap = np.abs(za - zb)
            jump = gap > np.maximum(p.jump_abs, p.jump_rel * near)
            na, nb = normals[(slice(None), *sa)], normals[(slice(None), *sb)]
            cosine = np.nan_to_num(_dot(na, nb), nan=1.0)
            concave = np.nan_to_num(_dot(nb - na, cam[(slice(None), *sb)] - cam[(slice(None), *sa)])) < 0
            crease = (cosine < cos_crease) & concave
            ca, cb = colour[(slice(None), *sa)], colour[(slice(None), *sb)]
            dcol = np.abs(ca[0] - cb[0]) + np.abs(ca[1] - cb[1]) + np.abs(ca[2] - cb[2])
            cut = jump | crease | (dcol > p.colour)
            kept.append(ok & ~cut)
            m = ok & cut
            cut_a.append(idx[sa][m])
            cut_b.append(idx[sb][m])
            rel = gap[m] / np.maximum(near[m], 1e-3)
            cut_f.append(np.stack([rel, jump[m], cosine[m], concave[m], dcol[m]], axis=1))
        comp = _components(valid, kept)
        big = np.bincount(comp) >= p.min_patch
        big[0] = False
        renumber = np.cumsum(big) * big
        flat = renumber[comp]
        self.labels = flat.reshape(h, w).astype(np.int32)
        self.n = int(renumber.max())
        # boundary links between different patches, summarised per adjacent pair
        la, lb = flat[np.concatenate(cut_a)], flat[np.concatenate(cut_b)]
        feats = np.concatenate(cut_f)
        m = (la != lb) & (la > 0) & (lb > 0)
        self.pairs, self.pair_links, self.pair_link_means = _group_pairs(la[m], lb[m], feats[m],
                                                                         np.ones(int(m.sum())), self.n)


def appearance_pixels(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel of the raw RGB image (each (H * W,)): hue bin (0..HUE_BINS - 1), saturation, and the
    (4, H * W) float64 planes grey gradient magnitude (texture), edge flag (gradient > 40),
    low-saturation flag and HSV value, to be summed per patch (``PatchStats``)."""
    rgb = np.ascontiguousarray(rgb, np.uint8)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV).reshape(-1, 3)
    hue = hsv[:, 0].astype(np.float64) / 180.0
    sat, value = hsv[:, 1].astype(np.float64) / 255.0, hsv[:, 2].astype(np.float64) / 255.0
    bins = np.minimum((hue * HUE_BINS).astype(np.int64), HUE_BINS - 1)
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gx, gy = cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1)
    gradient = np.sqrt(gx * gx + gy * gy).ravel().astype(np.float64)
    return bins, sat, np.stack([gradient, gradient > 40, sat < 0.15, value])


def _components(valid: np.ndarray, kept: list[np.ndarray]) -> np.ndarray:
    """(H * W,) connected patches 1..: pixels joined through the kept right / down links (0: no depth).

    The links become the odd cells of a (2H - 1, 2W - 1) grid between the pixels' even cells, so one
    4-connected labelling of that grid (OpenCV, linear time) is the graph's components.
    """
    h, w = valid.shape
    grid = np.zeros((2 * h - 1, 2 * w - 1), np.uint8)
    grid[::2, ::2] = valid
    grid[::2, 1::2] = kept[0]
    grid[1::2, ::2] = kept[1]
    _, labels = cv2.connectedComponents(grid, connectivity=4, ltype=cv2.CV_32S)
    return labels[::2, ::2].ravel()


def _group_pairs(a: np.ndarray, b: np.ndarray, feats: np.ndarray, weights: np.ndarray, n: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unordered region pairs (P, 2) with their summed link weights and weighted mean link features."""
    if not len(a):
        return np.zeros((0, 2), np.int64), np.zeros(0), np.zeros((0, LINK_FEATURES))
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo.astype(np.int64) * (n + 1) + hi
    uk, inv = np.unique(key, return_inverse=True)
    total = np.bincount(inv, weights=weights)
    means = np.stack([np.bincount(inv, weights=weights * feats[:, k]) / total for k in range(feats.shape[1])], axis=1)
    return np.stack([uk // (n + 1), uk % (n + 1)], axis=1), total, means


class PatchStats:
    """Per-patch sums, minima and maxima of the pixel quantities, so that the features of any union of
    patches follow from them without going back to the pixels (one pass over the frame)."""

    def __init__(self, patches: Patches):
        n = patches.n
        lab = patches.labels.ravel()
        # each patch's pixels side by side (raster order within a patch), so that every per-patch sum is
        # one reduceat over contiguous runs: a bincount per quantity took 10x as long, its adds to the
        # bin of neighbouring pixels (mostly the same patch) waiting for each other
        order = np.argsort(lab, kind='stable')
        order = order[np.searchsorted(lab[order], 1):]                 # label 0 (no patch) sorts first
        starts = np.searchsorted(lab[order], np.arange(1, n + 1))
        counts = np.diff(np.append(starts, len(order))).astype(np.float64)
        # the summed quantities, one row each, written in place (a stack of temporaries cost twice the memory
        # traffic): position, normal, normal classes, colour and its square, depth; second moments, appearance
        q = np.empty((_SUMMED, len(order)))
        q[0:3] = np.take(patches.xyz, order, axis=1)
        q[3:6] = np.take(patches.normals, order, axis=1)
        nz = q[5]   # the normals are float32: their thresholds too
        np.greater(nz, np.float32(0.8), out=q[6])
        np.less(nz, np.float32(-0.8), out=q[7])
        np.less(np.abs(nz), np.float32(0.3), out=q[8])
        q[9:12] = np.take(patches.colour, order, axis=1)
        np.multiply(q[9:12], q[9:12], out=q[12:15])
        q[15] = np.take(patches.depth, order)
        for k, (a, b) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
            np.multiply(q[a], q[b], out=q[16 + k])
        bins, sat, planes = appearance_pixels(patches.rgb)
        q[22:26] = np.take(planes, order, axis=1)
        np.multiply(q[25], q[25], out=q[26])
        summed = np.add.reduceat(q, starts, axis=1).T if n else np.zeros((0, _SUMMED))
        self.sums = np.concatenate([counts[:, None], summed[:, :16]], axis=1)
        # for the class model: the points' second moments, the saturation per hue bin (one bincount over
        # patch x bin), texture, greyness and brightness with its square
        hues = np.bincount(lab.astype(np.intp) * HUE_BINS + bins, weights=sat, minlength=(n + 1) * HUE_BINS)
        self.moments = np.concatenate([summed[:, 16:22], hues.reshape(n + 1, HUE_BINS)[1:], summed[:, 22:]], axis=1)
        if n:
            rows, cols = np.divmod(order, patches.shape[1])
            spatial = (q[0:3], np.stack([rows, cols]))
            self.lows = np.concatenate([np.minimum.reduceat(a, starts, axis=1) for a in spatial]).T
            self.highs = np.concatenate([np.maximum.reduceat(a, starts, axis=1) for a in spatial]).T
        else:
            self.lows, self.highs = np.zeros((0, 5)), np.zeros((0, 5))
        self.shape = patches.shape


def region_features(stats: PatchStats, mapping: np.ndarray, n: int) -> np.ndarray:
    """(n, REGION_FEATURES) float32 statistics of regions 1..n, where patch p belongs to region mapping[p].

    Pixel count (and its log); mean map position; lowest and highest point, height extent and the
    two horizontal extents (sorted); mean normal and the fractions of upward, downward and vertical
    normals; mean and spread of colour; mean depth and metric area; image height, width, border
    contact and fill of the image box.
    """
    group = mapping[1:] - 1            # region row of each patch 1..N
    sums = np.zeros((n, stats.sums.shape[1]))
    np.add.at(sums, group, stats.sums)
    lows = np.full((n, 5), np.inf)
    highs = np.full((n, 5), -np.inf)
    np.minimum.at(lows, group, stats.lows)
    np.maximum.at(highs, group, stats.highs)
    count = np.maximum(sums[:, 0], 1)
    mean = sums / count[:, None]
    extent = highs[:, :3] - lows[:, :3]
    horizontal = np.sort(extent[:, :2], axis=1)
    colour_mean = mean[:, 10:13]
    colour_spread = np.sqrt(np.maximum(mean[:, 13:16] - colour_mean ** 2, 0.0))
    depth_mean = mean[:, 16]
    r0, c0, r1, c1 = lows[:, 3], lows[:, 4], highs[:, 3], highs[:, 4]
    h, w = stats.shape
    border = ((r0 <= 0) | (c0 <= 0) | (r1 >= h - 1) | (c1 >= w - 1)).astype(np.float64)
    box = (r1 - r0 + 1) * (c1 - c0 + 1)
    columns = [sums[:, 0], np.log1p(sums[:, 0]), *mean[:, 1:4].T, lows[:, 2], highs[:, 2], extent[:, 2],
               horizontal[:, 0], horizontal[:, 1], *mean[:, 4:7].T, *mean[:, 7:10].T, *colour_mean.T,
               *colour_spread.T, depth_mean, sums[:, 0] * depth_mean ** 2 / 150.0 ** 2, r1 - r0 + 1, c1 - c0 + 1,
               border, sums[:, 0] / np.maximum(box, 1)]
    return np.stack(columns, axis=1).astype(np.float32)


def _region_sums(values: np.ndarray, mapping: np.ndarray, n: int) -> np.ndarray:
    """(n, k) sums over the patches of each region 1..n of per-patch rows ``values`` (patch 1..N)."""
    sums = np.zeros((n, values.shape[1]))
    np.add.at(sums, mapping[1:] - 1, values)
    return sums


def shape_features(stats: PatchStats, mapping: np.ndarray, n: int) -> np.ndarray:
    """(n, SHAPE_FEATURES) float32 point spread and appearance of regions 1..n (patch p in region mapping[p]).

    The square roots of the map-frame point covariance's eigenvalues (largest first), linearity,
    planarity and scattering (as in 3D point-cloud descriptors), the verticality of the largest
    and the smallest axis; the mean saturation per hue bin, gradient, edge and greyness fractions
    and brightness (``appearance_pixels``), and the spread of brightness.
    """
    count = np.maximum(_region_sums(stats.sums[:, :1], mapping, n)[:, 0], 1)
    mean_xyz = _region_sums(stats.sums[:, 1:4], mapping, n) / count[:, None]
    moments = _region_sums(stats.moments, mapping, n) / count[:, None]
    cov = np.zeros((n, 3, 3))
    k = 0
    for a in range(3):
        for b in range(a, 3):
            cov[:, a, b] = cov[:, b, a] = moments[:, k] - mean_xyz[:, a] * mean_xyz[:, b]
            k += 1
    eigenvalues, axes = np.linalg.eigh(cov)
    spread = np.sqrt(np.maximum(eigenvalues, 0.0))[:, ::-1]
    largest = np.maximum(spread[:, 0], 1e-6)
    appearance = moments[:, 6:]
    value_spread = np.sqrt(np.maximum(appearance[:, -1] - appearance[:, -2] ** 2, 0.0))
    columns = [*spread.T, (spread[:, 0] - spread[:, 1]) / largest, (spread[:, 1] - spread[:, 2]) / largest,
               spread[:, 2] / largest, np.abs(axes[:, 2, 2]), np.abs(axes[:, 2, 0]), *appearance[:, :-1].T,
               value_spread]
    return np.stack(columns, axis=1).astype(np.float32)


def context_features(patches: Patches, mapping: np.ndarray, base: np.ndarray) -> np.ndarray:
    """(n, CONTEXT_FEATURES) float32 surroundings of regions 1..n, from the patch boundaries between regions.

    Each boundary between two patches of different regions links the regions with weight
    log(1 + its pixel links). Per region: the link-weighted mean of its neighbours'
    ``CONTEXT_COLUMNS`` of ``base`` (region_features rows) and their difference from its own;
    its number of boundaries and their total weight; whether a neighbour's top lies within
    8 cm of its bottom with mostly upward normals (a supporting surface), the highest such
    top; and how many neighbours lie above it.
    """
    n = len(base)
    a, b = mapping[patches.pairs[:, 0]], mapping[patches.pairs[:, 1]]
    keep = a != b
    if not keep.any():
        return np.zeros((n, CONTEXT_FEATURES), np.float32)
    weight = np.log1p(patches.pair_links[keep])
    i = np.concatenate([a[keep], b[keep]]) - 1
    j = np.concatenate([b[keep], a[keep]]) - 1
    w = np.concatenate([weight, weight])
    total = np.bincount(i, weights=w, minlength=n)
    degree = np.bincount(i, minlength=n).astype(np.float64)
    around = np.stack([np.bincount(i, weights=w * base[j, c], minlength=n) for c in CONTEXT_COLUMNS], axis=1)
    around /= np.maximum(total, 1e-6)[:, None]
    relative = around - np.where(total[:, None] > 0, base[:, CONTEXT_COLUMNS], 0.0)
    support = (np.abs(base[j, 6] - base[i, 5]) < 0.08) & (base[j, 13] > 0.3)
    supported = np.bincount(i, weights=support.astype(np.float64), minlength=n) > 0
    support_top = np.zeros(n)
    np.maximum.at(support_top, i[support], base[j[support], 6])
    above = np.bincount(i, weights=(base[j, 5] > base[i, 6] - 0.03).astype(np.float64), minlength=n)
    columns = [around, relative, np.stack([degree, np.log1p(total), supported, support_top, above], axis=1)]
    return np.concatenate(columns, axis=1).astype(np.float32)


def pair_features(stats: np.ndarray, pairs: np.ndarray, links: np.ndarray, link_means: np.ndarray,
                  level: int) -> np.ndarray:
    """(P, PAIR_FEATURES) features of adjacent regions (rows of ``stats``: region - 1) for the merge model."""
    a, b = stats[pairs[:, 0] - 1], stats[pairs[:, 1] - 1]
    small, large = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    columns = [links, np.log1p(links), *link_means.T,
               np.sum(a[:, 10:13] * b[:, 10:13], axis=1),            # mean normals agree
               np.abs(a[:, 16:19] - b[:, 16:19]).sum(axis=1),        # mean colours differ
               np.abs(a[:, 19:22] - b[:, 19:22]).sum(axis=1),        # textures differ
               np.linalg.norm(a[:, 2:5] - b[:, 2:5], axis=1), small, large,
               np.abs(a[:, 5] - b[:, 5]), np.abs(a[:, 6] - b[:, 6]),
               np.minimum(a[:, 13], b[:, 13]), np.maximum(a[:, 13], b[:, 13]),
               np.minimum(a[:, 15], b[:, 15]), np.maximum(a[:, 15], b[:, 15]),
               links / np.exp(small), np.maximum(a[:, 6], b[:, 6]) - np.minimum(a[:, 5], b[:, 5]),
               np.full(len(pairs), float(level))]
    return np.stack(columns, axis=1).astype(np.float32)


def union_find(n: int, pairs: np.ndarray, probability: np.ndarray, threshold: float) -> np.ndarray:
    """(n + 1,) new region id of every region 0..n after merging pairs above ``threshold``, most likely first."""
    parent = np.arange(n + 1)

    def root(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for k in np.argsort(-probability, kind='stable'):
        if probability[k] < threshold:
            break
        ra, rb = root(int(pairs[k, 0])), root(int(pairs[k, 1]))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([root(i) for i in range(n + 1)])
    return np.unique(roots, return_inverse=True)[1]


@dataclass
class MergeLevel:
    """One level of the agglomeration: the regions' label image and count, their adjacent pairs' features."""

    labels: np.ndarray
    n: int
    pairs: np.ndarray
    features: np.ndarray


def merge_regions(patches: Patches, stats: PatchStats, probability: Callable[[np.ndarray], np.ndarray] | None, *,
                  threshold: float = 0.5, levels: int = 2,
                  on_level: Callable[[MergeLevel], np.ndarray | None] | None = None
                  ) -> tuple[np.ndarray, int, np.ndarray]:
    """Agglomerate the patches for ``levels`` rounds: (label image, number of regions, patch -> region).

    Each round computes the features of every adjacent pair of the current regions and merges
    the pairs whose ``probability(features)`` reaches ``threshold`` (union-find, most likely
    first). ``on_level(level)`` sees every round (training data); when it returns an array, that
    is used as the round's probabilities instead (the oracle merge of training).
    """
    mapping, n = np.arange(patches.n + 1), patches.n
    pairs, links, means = patches.pairs, patches.pair_links, patches.pair_link_means
    for level in range(levels):
        if not len(pairs):
            break
        features = pair_features(region_features(stats, mapping, n), pairs, links, means, level)
        chosen = on_level(MergeLevel(mapping[patches.labels], n, pairs, features)) if on_level is not None else None
        prob = chosen if chosen is not None else probability(features)
        renumber = union_find(n, pairs, prob, threshold)
        mapping, n = renumber[mapping], int(renumber.max())
        a, b = mapping[patches.pairs[:, 0]], mapping[patches.pairs[:, 1]]
        m = a != b
        pairs, links, means = _group_pairs(a[m], b[m], patches.pair_link_means[m], patches.pair_links[m], n)
    return mapping[patches.labels], n, mapping
