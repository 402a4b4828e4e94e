"""SGGen evaluations: a detector's mask AP on the rendered dataset, and the global graph it leads to.

``dataset_metrics`` runs a detector on a dataset split (essg_perception.detection_dataset) and
scores masks (essg_perception.detector_eval). ``path_graph_metrics`` fuses the local graphs of
fixed, seeded walks through scenes with the same LocalGraphBuilder and GlobalGraphFusion as the
nodes, and scores the global graph against the scene's ground truth (essg_graph.metrics), so
several detectors can be compared on the same frames.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from essg_graph.fusion import GlobalGraphFusion, Op
from essg_graph.metrics import evaluate
from essg_perception.detection_dataset import iter_split
from essg_perception.detector_eval import DetectionMetrics, FrameMatches, evaluate_matches, frames_of_dataset
from essg_perception.frame import Frame
from essg_sim_bridge.actions import NUM_ACTIONS, STOP
from essg_sim_bridge.backend import SimConfig
from essg_sim_bridge.simulator import EmbeddedSimulator


@dataclass
class PathResult:
    """One detector's walk through one scene: global graph precision and recall, replacements, time."""

    scene: str
    detector: str
    steps: int
    nodes: int
    tp_node: int
    p_node: float
    r_node: float
    p_edge: float
    r_edge: float
    replaced: int = 0              # REPLACE operations on nodes over the walk (label changed by votes)
    ms_per_frame: float = 0.0


@dataclass
class PathSummary:
    """One detector's walks over all scenes."""

    detector: str
    results: list[PathResult] = field(default_factory=list)

    def mean(self, attr: str) -> float:
        """Mean of the attribute ``attr`` over the walks (0.0 without any)."""
        return float(np.mean([getattr(r, attr) for r in self.results])) if self.results else 0.0


def dataset_results(detector, data, split: str = 'val', scenes=None, min_pixels: int = 50, progress: bool = True
                    ) -> tuple[list[FrameMatches], float]:
    """The detector's matches with the ground truth on every frame of a split, and ms per frame."""

    results, seconds = [], 0.0
    for frames in tqdm(list(iter_split(data, split, scenes)), desc=f'evaluate {split}', unit='scene',
                       disable=not progress):
        t0 = time.perf_counter()
        results += frames_of_dataset(detector, frames, min_pixels)
        seconds += time.perf_counter() - t0
    return results, 1000 * seconds / max(len(results), 1)


def dataset_metrics(detector, data, split: str = 'val', scenes=None, min_pixels: int = 50,
                    progress: bool = True) -> tuple[DetectionMetrics, float]:
    """Mask AP / recall of ``detector`` on a split, and its mean milliseconds per frame."""
    results, ms = dataset_results(detector, data, split, scenes, min_pixels, progress)
    return evaluate_matches(results), ms


def threshold_sweep(results: list[FrameMatches], thresholds) -> list[tuple[float, DetectionMetrics]]:
    """Metrics of the same detections kept above each score threshold (run the detector at 0 once)."""
    return [(float(thr), evaluate_matches(results, thr)) for thr in thresholds]


def walk(sim, steps: int, seed: int) -> list:
    """A seeded walk of ``steps`` actions that never repeats a blocked move: a fixed path per scene."""
    rng = np.random.default_rng(seed)
    vp = sim.random_viewpoint(seed)
    path = [vp]
    for _ in range(steps):
        for _ in range(20):
            a = int(rng.integers(NUM_ACTIONS))
            if a == STOP:
                continue
            nxt, blocked = sim.transition(vp, a)
            if not blocked:
                break
        vp = nxt
        path.append(vp)
    return path


def path_graph_metrics(builders: dict, scenes: list[str], *, steps: int = 30, seed: int = 0, width: int = 300,
                       height: int = 300, progress: bool = True) -> dict[str, PathSummary]:
    """Per detector name (``builders``: name -> LocalGraphBuilder): global graph metrics of fixed walks."""

    sim = EmbeddedSimulator(SimConfig(width=width, height=height))
    out = {name: PathSummary(name) for name in builders}
    for scene in tqdm(scenes, desc='walks', unit='scene', disable=not progress):
        sim.load(scene)
        gt = sim.ground_truth()
        path = walk(sim, steps, seed)
        frames = [Frame.from_observation(sim.render(vp)) for vp in path]
        for name, builder in builders.items():
            fusion = GlobalGraphFusion()
            fusion.reset(scene=scene)
            replaced, t0 = 0, time.perf_counter()
            for t, frame in enumerate(frames):
                frame.step = t
                result = fusion.fuse(builder.build(frame).local, t)
                replaced += result.count(Op.REPLACE)
            ms = 1000 * (time.perf_counter() - t0) / len(frames)
            m = evaluate(fusion.graph, gt)
            out[name].results.append(PathResult(scene=scene, detector=name, steps=steps, nodes=len(fusion.graph.nodes),
                                                tp_node=m.tp_node, p_node=m.p_node, r_node=m.r_node, p_edge=m.p_edge,
                                                r_edge=m.r_edge, replaced=replaced, ms_per_frame=ms))
    return out
