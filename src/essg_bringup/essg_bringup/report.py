"""The report of a recorded episode: the metrics table, caption, timings, and its two pictures.

Everything comes from the bag (essg_bringup.episodes), so the demo's report and any later look
at the same bag say the same. ``write_report`` writes ``report.md``, ``graph.png`` (the final
global graph, node-link), ``topdown.png`` (the floorplan from above with the trajectory from
the odometry and the final graph's boxes and edges) and ``graph.json`` (node-link JSON).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from essg_bringup.episodes import STAGES, RecordedEpisode, loop_rate, stage_times
from essg_bringup.errors import EssgBringupError
from essg_graph.drawing import DrawingError, draw_graph, draw_graph_on_map
from essg_graph.metrics import GraphMetrics, ResultsTable, diversity, score, similarity
from essg_sim_bridge.pictures import draw_topdown
from essg_sim_bridge.scenes import load_scene


class ReportError(EssgBringupError):
    """The report cannot be made: the episode lacks its ground truth or graph, or a file cannot be written."""


@dataclass
class ReportInputs:
    """What the report says beyond the bag: the run's choices, phase times and CPU per node."""

    title: str
    facts: list[tuple[str, str]] = field(default_factory=list)     # (what, value) lines at the top
    phases: list[tuple[str, float]] = field(default_factory=list)  # (phase, seconds) of the run
    cpu: dict[str, float] = field(default_factory=dict)            # node -> CPU seconds in the episode
    files: list[tuple[str, str]] = field(default_factory=list)     # (what, path) besides the pictures


def end_text(ep: RecordedEpisode, max_steps: int | None = None) -> str:
    """How the episode ended, in words: stopped by the policy, the step budget, or cut short by the recording."""
    if ep.end == 'STOPPED':
        return f'stopped by the policy after {ep.steps} steps'
    if ep.end == 'MAX_STEPS':
        return f'{ep.steps} steps: the step budget' + (f' ({max_steps})' if max_steps else '')
    return f'{ep.end} at step {ep.steps} (the recording ends before the episode did)'


def metrics_text(ep: RecordedEpisode, m: GraphMetrics) -> str:
    """The results table of the episode's final graph, its match counts, Sim, Div and p_t."""
    table = ResultsTable()
    table.add(ep.policy or 'unknown', ep.steps, m, ep.scene)
    assert ep.final_graph is not None
    return '\n'.join([
        table.to_text(),
        '',
        f'nodes: {m.tp_node} matched of {m.n_pred_node} predicted, {m.n_gt_node} in the ground truth',
        f'edges: {m.tp_edge} matched of {m.n_pred_edge} predicted, {m.n_gt_edge} in the ground truth',
        f'Sim (eq. 2) {similarity(m):.4f}   Div (eq. 3) {diversity(ep.final_graph)}   '
        f'p_t (eq. 4) {score(m, ep.final_graph, ep.steps):.4f}'])


def timing_lines(ep: RecordedEpisode) -> list[str]:
    """Per node median / max ms per step (bag receive times) and the lock-step rate."""
    stages = stage_times(ep.timings)
    lines = ['| node | median ms / step | max ms | steps |', '| --- | --- | --- | --- |']
    for name in STAGES:
        values = stages[name]
        if values:
            lines.append(f'| {name} | {1e3 * np.median(values):.1f} | {1e3 * max(values):.1f} | {len(values)} |')
    if stages['step']:
        lines.append(f'| **one step** | {1e3 * np.median(stages["step"]):.1f} | {1e3 * max(stages["step"]):.1f} '
                     f'| {len(stages["step"])} |')
        lines.append('')
        lines.append(f'lock-step loop: {len(stages["step"])} steps at {loop_rate(ep.timings):.2f} steps/s '
                     f'(first frame to last frame, across separate processes)')
    return lines


def draw_topdown_with_graph(ep: RecordedEpisode, path: str | Path) -> Path:
    """The floorplan from above, the trajectory (odometry) and the final graph's boxes and edges."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415  heavy: matplotlib
    from matplotlib.figure import Figure  # noqa: PLC0415  heavy: matplotlib

    scene = load_scene(ep.scene)
    xmin, ymin, xmax, ymax = scene.extent
    aspect = (ymax - ymin + 0.6) / max(xmax - xmin + 0.6, 1e-3)
    fig = Figure(figsize=(8, max(4.0, 8 * aspect)), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    trajectory = _dedupe(ep.trajectory)
    draw_topdown(ax, scene, trajectory=trajectory, labels=False,
                 viewpoint=trajectory[-1] if trajectory else None)
    if ep.final_graph is not None:
        draw_graph_on_map(ax, ep.final_graph, labels=True, edges=True, alpha=0.25, fontsize=5)
    if trajectory:
        start = trajectory[0]
        ax.plot([start[0] * 0.25], [start[1] * 0.25], 's', color=(0.1, 0.6, 0.1), markersize=7, zorder=7)
    n = len(ep.final_graph.nodes) if ep.final_graph is not None else 0
    ax.set_title(f'{scene.name} ({scene.room_type}): path of {ep.steps} steps (start: green square) and the '
                 f'final graph ({n} nodes)', fontsize=8)
    fig.tight_layout()
    path = Path(path)
    try:
        fig.savefig(path)
    except OSError as exc:
        raise ReportError(f'cannot write {path}: {exc}') from exc
    return path


def _dedupe(trajectory: Sequence[tuple[int, int, int]]) -> list[tuple[int, int, int]]:
    """Consecutive repeats (a resent frame, a blocked move) drawn once."""
    out: list[tuple[int, int, int]] = []
    for v in trajectory:
        if not out or tuple(out[-1]) != tuple(v):
            out.append(tuple(v))
    return out


def write_report(ep: RecordedEpisode, out: str | Path, inputs: ReportInputs, *,
                 max_steps: int | None = None) -> tuple[str, dict[str, Path]]:
    """Write report.md, graph.png, topdown.png and graph.json into ``out``; return (report text, files)."""

    out = Path(out)
    if ep.final_graph is None or ep.ground_truth is None:
        raise ReportError(f'episode {ep.episode} of {ep.bag} has no '
                          f'{"global graph" if ep.final_graph is None else "ground truth"}: nothing to report')
    m = ep.metrics()
    files = {'graph.json': ep.final_graph.save_json(out / 'graph.json')}
    try:
        files['graph.png'] = draw_graph(ep.final_graph, out / 'graph.png',
                                        title=f'{ep.scene}, episode {ep.episode}, step {ep.final_graph.step}: '
                                              f'{len(ep.final_graph.nodes)} nodes, {len(ep.final_graph.edges)} edges')
    except DrawingError as exc:
        raise ReportError(str(exc)) from exc
    files['topdown.png'] = draw_topdown_with_graph(ep, out / 'topdown.png')
    lines = [f'# {inputs.title}', '']
    lines += [f'- {what}: {value}' for what, value in
              [('episode', f'{ep.episode}, {end_text(ep, max_steps)}')] + inputs.facts]
    lines += ['', '## Final global scene graph against the ground truth', '', '```', metrics_text(ep, m), '```', '',
              '## Caption', '', ep.caption or '(no caption recorded)', '', '## Timings', '']
    if inputs.phases:
        lines += ['| phase | s |', '| --- | --- |'] + [f'| {p} | {s:.1f} |' for p, s in inputs.phases] + ['']
    if ep.timings:
        lines += ['Per node, from the bag\'s receive times (transport included):', ''] + timing_lines(ep) + ['']
    if inputs.cpu:
        lines += ['CPU seconds per node process during the episode: '
                  + ', '.join(f'{n} {s:.1f}' for n, s in inputs.cpu.items()), '']
    lines += ['## Files', '']
    lines += [f'- {what}: `{path}`' for what, path in inputs.files]
    lines += [f'- {name}: `{path}`' for name, path in files.items()]
    text = '\n'.join(lines) + '\n'
    report = out / 'report.md'
    try:
        report.write_text(text)
    except OSError as exc:
        raise ReportError(f'cannot write {report}: {exc}') from exc
    files['report.md'] = report
    return text, files
