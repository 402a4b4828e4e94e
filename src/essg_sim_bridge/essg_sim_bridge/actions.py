"""The paper's action space: 9 moves (8 directions + stay) x 3 rotations (-90, 0, +90 degrees).

Moves and rotations use NavAction's constants. An action index packs both:
``action_index(move, rotate) = move * 3 + (rotate + 1)``, so index 0..26; the stop action is
stay + no rotation (``STOP = 1``). The move is applied first, one grid cell relative to the
current heading (diagonals move one cell along both axes), then the rotation (+1 turns
counter-clockwise, i.e. yaw + 90 degrees, REP 103).
"""
from __future__ import annotations

from dataclasses import dataclass

from essg_sim_bridge.errors import EssgSimBridgeError

STAY, FORWARD, FORWARD_LEFT, LEFT, BACK_LEFT, BACK, BACK_RIGHT, RIGHT, FORWARD_RIGHT = range(9)
MOVE_NAMES = ('stay', 'forward', 'forward_left', 'left', 'back_left', 'back', 'back_right', 'right',
              'forward_right')
ROTATE_RIGHT, NO_ROTATION, ROTATE_LEFT = -1, 0, 1
ROTATE_NAMES = {ROTATE_RIGHT: 'rotate_right', NO_ROTATION: 'no_rotation', ROTATE_LEFT: 'rotate_left'}
NUM_MOVES, NUM_ROTATIONS = 9, 3
NUM_ACTIONS = NUM_MOVES * NUM_ROTATIONS

# (forward, left) cell offsets of each move in the agent's frame
MOVE_OFFSETS: tuple[tuple[int, int], ...] = (
    (0, 0), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))


class ActionError(EssgSimBridgeError, ValueError):
    """An action index, move or rotation outside the action space."""


def action_index(move: int, rotate: int) -> int:
    """The index 0..26 of (move, rotate)."""
    if not isinstance(move, int) or not 0 <= move < NUM_MOVES:
        raise ActionError(f'move {move!r} is not one of 0..8 (STAY..FORWARD_RIGHT)')
    if rotate not in (-1, 0, 1):
        raise ActionError(f'rotate {rotate!r} is not -1, 0 or +1')
    return move * NUM_ROTATIONS + (rotate + 1)


def decode_action(index: int) -> tuple[int, int]:
    """(move, rotate) of an action index."""
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < NUM_ACTIONS:
        raise ActionError(f'action index {index!r} is not one of 0..{NUM_ACTIONS - 1}')
    return index // NUM_ROTATIONS, index % NUM_ROTATIONS - 1


STOP = action_index(STAY, NO_ROTATION)


def is_stop(index: int) -> bool:
    """Whether an action index is the stop action."""
    return index == STOP


def action_name(index: int) -> str:
    """Readable name of an action index ('stop', or move+rotation such as 'forward+rotate_left')."""
    move, rotate = decode_action(index)
    return 'stop' if index == STOP else f'{MOVE_NAMES[move]}+{ROTATE_NAMES[rotate]}'


def world_offset(move: int, heading: int) -> tuple[int, int]:
    """Grid offset (dx, dy) in map of ``move`` made with ``heading`` (0 = +x, 1 = +y, 2 = -x, 3 = -y)."""
    f, left = MOVE_OFFSETS[move]
    # heading h turns the agent frame by h * 90 degrees: forward (1,0)->(0,1)->(-1,0)->(0,-1)
    for _ in range(heading % 4):
        f, left = -left, f
    return f, left


# episode rules ---------------------------------------------------------------------------------------
RUNNING, STOPPED, MAX_STEPS = 'running', 'stopped', 'max_steps'
MAX_EPISODE_STEPS = 40   # the paper's T <= 40


@dataclass(frozen=True)
class EpisodeRules:
    """When an episode ends (paper section 5.2.2): on the stop action, or when the step budget is spent.

    One rule for the sim_bridge node, the policy node and the cached episodes of training and
    evaluation. NoS counts the actions taken, the stop included: an episode has at most
    ``max_steps`` actions, and the frame after the last move is still observed.
    """

    max_steps: int = MAX_EPISODE_STEPS

    def __post_init__(self) -> None:
        if not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ActionError(f'max_steps must be an integer >= 1, got {self.max_steps!r}')

    def outcome(self, action: int, moves: int) -> str:
        """RUNNING, STOPPED or MAX_STEPS after ``action``, where ``moves`` counts the non-stop actions so far."""
        if action == STOP:
            return STOPPED
        return MAX_STEPS if moves >= self.max_steps else RUNNING

    def budget_spent(self, step: int) -> bool:
        """Whether no action may follow the frame of ``step`` but the stop (the policy's answer there)."""
        return step >= self.max_steps
