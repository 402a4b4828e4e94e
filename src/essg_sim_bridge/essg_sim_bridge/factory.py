"""Simulator backends by name, as the sim_bridge node's ``backend`` parameter chooses them."""
from __future__ import annotations

from essg_sim_bridge.backend import SimConfig, SimulatorBackend, SimulatorError
from essg_sim_bridge.simulator import EmbeddedSimulator

BACKENDS = ('embedded', 'ai2thor')


def make_backend(name: str = 'embedded', config: SimConfig | None = None, **kwargs) -> SimulatorBackend:
    """A backend by name: ``embedded`` (default) or ``ai2thor`` (needs the ai2thor package and its build)."""
    config = config or SimConfig()
    if name == 'embedded':
        return EmbeddedSimulator(config)
    if name == 'ai2thor':
        from essg_sim_bridge.ai2thor_backend import Ai2ThorBackend  # noqa: PLC0415  optional: imports ai2thor
        return Ai2ThorBackend(config, **kwargs)
    raise SimulatorError(f'unknown simulator backend {name!r} (embedded or ai2thor)')
