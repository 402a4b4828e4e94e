"""Fixed-size vectors of the local and global scene graphs: the policy's graph inputs (Fig. 4).

LSSG vector (what is in view now), length ``LSSG_DIM``:
  - per class (117): log(1 + number of in-view objects of the class)
  - per predicate (16): log(1 + number of local edges with the predicate)
  - 8 egocentric sectors (45 deg each, sector 0 straight ahead, counter-clockwise):
    log(1 + objects whose box centre lies in the sector)
  - 3 totals: log(1 + nodes), log(1 + edges), mean object distance / 5 m

GSSG vector (what has been built so far, relative to the agent), length ``GSSG_DIM``:
  - per class (117): log(1 + number of global nodes of the class)
  - per predicate (16): log(1 + number of global edges with the predicate)
  - 8 sectors x 3 distance rings (< 1 m, 1-2.5 m, > 2.5 m) around the agent, heading-aligned:
    log(1 + global nodes there): where the known objects are, so the policy can look elsewhere
  - 8 sectors: mean number of viewpoints of the nodes there / 10 (how well they were seen, eq. 3)
  - 4 totals: log(1 + nodes), log(1 + edges), log(1 + Div), step / 40

Both are deterministic functions of the graph and the agent pose; the policy node, the
training episodes and replay compute them with this module.
"""
from __future__ import annotations

import math

import numpy as np

from essg_graph.labels import CLASS_INDEX, OBJECT_CLASSES, PREDICATE_INDEX, PREDICATES
from essg_graph.scene_graph import SceneGraph

N_CLASSES, N_PREDICATES, N_SECTORS = len(OBJECT_CLASSES), len(PREDICATES), 8
RINGS = (1.0, 2.5)
LSSG_DIM = N_CLASSES + N_PREDICATES + N_SECTORS + 3
GSSG_DIM = N_CLASSES + N_PREDICATES + N_SECTORS * (len(RINGS) + 1) + N_SECTORS + 4
MAX_STEPS = 40


def _histograms(graph: SceneGraph) -> tuple[np.ndarray, np.ndarray]:
    classes = np.zeros(N_CLASSES, np.float32)
    for node in graph.nodes.values():
        if node.label in CLASS_INDEX:
            classes[CLASS_INDEX[node.label]] += 1
    predicates = np.zeros(N_PREDICATES, np.float32)
    for rel in graph.edges.values():
        if rel.predicate in PREDICATE_INDEX:
            predicates[PREDICATE_INDEX[rel.predicate]] += 1
    return np.log1p(classes), np.log1p(predicates)


def _polar(graph: SceneGraph, position, yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sector index, distance and viewpoint count of every node, relative to the agent."""
    if not graph.nodes:
        return np.zeros(0, int), np.zeros(0), np.zeros(0)
    centers = np.array([n.box.center[:2] for n in graph.nodes.values()])
    views = np.array([len(n.viewpoints) for n in graph.nodes.values()], float)
    d = centers - np.asarray(position[:2])
    angle = (np.arctan2(d[:, 1], d[:, 0]) - yaw + math.pi / N_SECTORS) % (2 * math.pi)
    sector = np.minimum((angle / (2 * math.pi / N_SECTORS)).astype(int), N_SECTORS - 1)
    return sector, np.linalg.norm(d, axis=1), views


def lssg_vector(local: SceneGraph, camera_position, camera_yaw: float) -> np.ndarray:
    """The LSSG vector (LSSG_DIM,) float32 of a local graph seen from the camera pose (module docstring)."""
    classes, predicates = _histograms(local)
    sector, dist, _ = _polar(local, camera_position, camera_yaw)
    sectors = np.log1p(np.bincount(sector, minlength=N_SECTORS)).astype(np.float32)
    totals = np.array([math.log1p(len(local.nodes)), math.log1p(len(local.edges)),
                       float(dist.mean()) / 5.0 if len(dist) else 0.0], np.float32)
    return np.concatenate([classes, predicates, sectors, totals])


def gssg_vector(graph: SceneGraph, agent_position, agent_yaw: float, step: int) -> np.ndarray:
    """The GSSG vector (GSSG_DIM,) float32 of the global graph around the agent at ``step`` (module docstring)."""
    classes, predicates = _histograms(graph)
    sector, dist, views = _polar(graph, agent_position, agent_yaw)
    ring = np.searchsorted(np.asarray(RINGS), dist) if len(dist) else np.zeros(0, int)
    grid = np.zeros((N_SECTORS, len(RINGS) + 1), np.float32)
    np.add.at(grid, (sector, ring), 1.0)
    view_sum = np.bincount(sector, weights=views, minlength=N_SECTORS)
    count = np.bincount(sector, minlength=N_SECTORS)
    mean_views = np.where(count > 0, view_sum / np.maximum(count, 1), 0.0).astype(np.float32) / 10.0
    div = float(views.sum())
    totals = np.array([math.log1p(len(graph.nodes)), math.log1p(len(graph.edges)), math.log1p(div),
                       step / MAX_STEPS], np.float32)
    return np.concatenate([classes, predicates, np.log1p(grid).ravel(), mean_views, totals])


def pose_vector(position, yaw: float, start_position, start_yaw: float) -> np.ndarray:
    """LSTM+Act+Pose's pose input: position relative to the start (in the start heading's frame, /5 m)
    and the heading relative to the start as (cos, sin)."""
    c, s = math.cos(-start_yaw), math.sin(-start_yaw)
    dx, dy = position[0] - start_position[0], position[1] - start_position[1]
    rel = yaw - start_yaw
    return np.array([(c * dx - s * dy) / 5.0, (s * dx + c * dy) / 5.0, math.cos(rel), math.sin(rel)], np.float32)


POSE_DIM = 4
