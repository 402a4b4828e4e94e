"""What became of every frame the perception node received: processed, answered again, dropped, missed.

Pure Python (no rclpy), so the counting is unit-testable; the node publishes ``values()`` on
``/diagnostics`` (docs/perception.md, "Frame accounting").

What a node can and cannot count: a frame that reaches the callback is counted exactly once as
``processed``, ``resent`` (a repeated (episode, step), answered with the last graph) or
``dropped`` (by reason). A frame lost *before* the callback (a keep-last DDS queue that
overflowed while the node was busy, a best-effort sample dropped on the wire) is invisible to
the node; it is inferred from the step numbers instead: a frame (episode e, step t) after the
newest step s < t - 1 of the same episode means steps s + 1 .. t - 1 never arrived
(``missing_steps``, one ``step_gaps`` per hole).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field


@dataclass
class StepGap:
    """Steps ``first`` .. ``last`` of ``episode`` never reached the node."""

    episode: int
    first: int
    last: int

    @property
    def count(self) -> int:
        """The number of missing steps."""
        return self.last - self.first + 1

    def __str__(self) -> str:
        steps = f'step {self.first}' if self.first == self.last else f'steps {self.first}..{self.last}'
        return f'episode {self.episode} {steps}'


@dataclass
class FrameAccounting:
    """Counters of the frames of one perception node (every count only grows)."""

    received: int = 0
    processed: int = 0
    resent: int = 0
    dropped: Counter = field(default_factory=Counter)           # reason -> frames
    step_gaps: int = 0
    missing_steps: int = 0
    unknown_labels: Counter = field(default_factory=Counter)    # label -> instances left out
    empty_run: int = 0              # processed frames in a row without any object
    empty_since: tuple[int, int] | None = None                  # (episode, step) where that run began
    last_gap: StepGap | None = None
    last_drop: str = ''             # 'episode e step t: <reason>: <message>'
    _episode: int | None = None
    _step: int = -1
    _episodes_seen: int = 0

    @property
    def dropped_total(self) -> int:
        """Frames received and dropped, every reason."""
        return sum(self.dropped.values())

    def receive(self, episode: int, step: int) -> StepGap | None:
        """Count a frame that reached the node; the gap of steps before it that never did, if any."""
        self.received += 1
        gap = None
        if episode == self._episode:
            if step > self._step + 1:
                gap = StepGap(episode, self._step + 1, step - 1)
            self._step = max(self._step, step)
        elif self._episode is None or episode > self._episode:
            if self._episodes_seen and step > 0:   # a new episode whose first steps never came
                gap = StepGap(episode, 0, step - 1)
            self._episode, self._step = episode, step
            self._episodes_seen += 1
        if gap is not None:
            self.step_gaps += 1
            self.missing_steps += gap.count
            self.last_gap = gap
        return gap

    def drop(self, episode: int, step: int, reason: str, message: str) -> None:
        """Count a received frame that was dropped (invalid, implausible, or its graph could not be built)."""
        self.dropped[reason] += 1
        self.last_drop = f'episode {episode} step {step}: {reason}: {message}'

    def resend(self) -> None:
        """Count a repeated (episode, step) answered with the last local graph."""
        self.resent += 1

    def process(self, episode: int, step: int, objects: int) -> int:
        """Count a frame whose local graph went out; the length of the run of frames without objects."""
        self.processed += 1
        if objects:
            self.empty_run, self.empty_since = 0, None
        else:
            if not self.empty_run:
                self.empty_since = (episode, step)
            self.empty_run += 1
        return self.empty_run

    def leave_out(self, labels) -> list[str]:
        """Count instances left out for their unknown labels; the labels seen for the first time."""
        new = sorted({label for label in labels if label not in self.unknown_labels})
        self.unknown_labels.update(labels)
        return new

    def values(self) -> dict[str, str]:
        """The counters as diagnostic key-values (strings), stable keys first."""
        out = {'received': self.received, 'processed': self.processed, 'resent': self.resent,
               'dropped': self.dropped_total, 'step_gaps': self.step_gaps, 'missing_steps': self.missing_steps,
               'unknown_label_instances': sum(self.unknown_labels.values()),
               'frames_without_objects_in_a_row': self.empty_run}
        out.update({f'dropped_{reason}': n for reason, n in sorted(self.dropped.items())})
        if self._episode is not None:
            out['last_episode'], out['last_step'] = self._episode, self._step
        if self.last_gap is not None:
            out['last_missing'] = str(self.last_gap)
        if self.last_drop:
            out['last_dropped'] = self.last_drop
        if self.unknown_labels:
            out['unknown_labels'] = ', '.join(f'{k} ({v})' for k, v in sorted(self.unknown_labels.items()))
        return {k: str(v) for k, v in out.items()}

    def summary(self) -> str:
        """One line: received, processed, resent, dropped by reason, missing steps."""
        reasons = ', '.join(f'{r} {n}' for r, n in sorted(self.dropped.items()))
        return (f'frames in {self.received}, local graphs out {self.processed}, resent {self.resent}, '
                f'dropped {self.dropped_total}{f" ({reasons})" if reasons else ""}, '
                f'missing steps {self.missing_steps} in {self.step_gaps} gap(s)')
