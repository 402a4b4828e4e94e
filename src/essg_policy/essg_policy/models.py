"""The navigation model of Fig. 4 and its ablations (Table 2) and the LSTM+Act+Pose baseline.

Inputs per step t: the frozen ResNet feature of the RGB frame, the LSSG vector (through an
LSTM over the LSSG sequence), the GSSG vector (through an LSTM over the GSSG sequence), the
previous action (an embedding), and for LSTM+Act+Pose the pose vector instead of the graphs;
with ``use_map`` (ours v2) the egocentric map (essg_policy.egomap) through a small CNN as well.
They are concatenated into a two-layer LSTM; an MLP gives logits over the 27 actions.
"""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

from essg_common.files import atomic_torch_save, file_sha256
from essg_policy.egomap import MAP_SHAPE
from essg_policy.inference import export_policy
from essg_policy.policy_config import PolicyConfig
from essg_policy.vectorize import GSSG_DIM, LSSG_DIM, POSE_DIM
from essg_sim_bridge.actions import NUM_ACTIONS, NUM_MOVES, NUM_ROTATIONS


class PolicyNet(nn.Module):
    """Sequence model: inputs (B, T, ·) -> action logits (B, T, 27); or one step with a carried state."""

    def __init__(self, config: PolicyConfig = PolicyConfig()):
        super().__init__()
        self.config = c = config
        self.rgb = nn.Sequential(nn.Linear(c.feature_dim, c.rgb_hidden), nn.ReLU())
        self.action = nn.Embedding(NUM_ACTIONS + 1, c.action_embedding)
        width = c.rgb_hidden + c.action_embedding
        if c.use_lssg:
            self.lssg_lstm = nn.LSTM(LSSG_DIM, c.graph_hidden, batch_first=True)
            width += c.graph_hidden
        if c.use_gssg:
            self.gssg_lstm = nn.LSTM(GSSG_DIM, c.graph_hidden, batch_first=True)
            width += c.graph_hidden
        if c.use_pose:
            self.pose = nn.Sequential(nn.Linear(POSE_DIM, 32), nn.ReLU())
            width += 32
        if c.use_map:
            self.map_net = map_encoder(c.map_hidden)
            width += c.map_hidden
        self.core = nn.LSTM(width, c.hidden, num_layers=2, batch_first=True)
        outputs = NUM_MOVES + NUM_ROTATIONS if c.factorised else NUM_ACTIONS
        self.head = nn.Sequential(nn.Linear(c.hidden, 128), nn.ReLU(), nn.Linear(128, outputs))

    def forward(self, inputs: dict[str, torch.Tensor], state: dict | None = None) -> tuple[torch.Tensor, dict]:
        """``inputs``: feature (B,T,128), prev_action (B,T) long, lssg (B,T,·), gssg (B,T,·), pose (B,T,4),
        map (B,T,10,16,16) uint8."""
        out, new_state = self.trunk(inputs, state)
        return self.logits(out), new_state

    def logits(self, core: torch.Tensor) -> torch.Tensor:
        """The 27 action logits of the core output (B, T, hidden)."""
        logits = self.head(core)
        if self.config.factorised:   # move + rotation logits: the joint softmax is the product of the two
            logits = (logits[..., :NUM_MOVES, None] + logits[..., None, NUM_MOVES:]).flatten(-2)
        return logits

    def trunk(self, inputs: dict[str, torch.Tensor], state: dict | None = None) -> tuple[torch.Tensor, dict]:
        """The core LSTM's output (B, T, hidden) before the action head (PPO's critic reads it too)."""
        state = state or {}
        parts = [self.rgb(inputs['feature']), self.action(inputs['prev_action'])]
        new_state = {}
        if self.config.use_lssg:
            out, new_state['lssg'] = self.lssg_lstm(inputs['lssg'], state.get('lssg'))
            parts.append(out)
        if self.config.use_gssg:
            out, new_state['gssg'] = self.gssg_lstm(inputs['gssg'], state.get('gssg'))
            parts.append(out)
        if self.config.use_pose:
            parts.append(self.pose(inputs['pose']))
        if self.config.use_map:
            maps = inputs['map']
            flat = maps.reshape((-1,) + MAP_SHAPE).float() / 255.0
            parts.append(self.map_net(flat).reshape(maps.shape[:-3] + (-1,)))
        out, new_state['core'] = self.core(torch.cat(parts, dim=-1), state.get('core'))
        return out, new_state


def map_encoder(hidden: int) -> nn.Sequential:
    """The egocentric map (N, C, 16, 16) -> (N, hidden): two stride-2 convolutions and a linear layer."""
    channels, size = MAP_SHAPE[0], MAP_SHAPE[1] // 4
    return nn.Sequential(nn.Conv2d(channels, 16, 3, stride=2, padding=1), nn.ReLU(),
                         nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(), nn.Flatten(),
                         nn.Linear(32 * size * size, hidden), nn.ReLU())


def save_policy(model: PolicyNet, path: str | Path, *, half: bool = False, **meta) -> Path:
    """The checkpoint, and its numpy export beside it (essg_policy.inference: what acting loads). ``half``:
    float16 weights (half the size; the committed checkpoint), loaded back as float32."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.half() if half and v.is_floating_point() else v for k, v in model.state_dict().items()}
    atomic_torch_save({'config': asdict(model.config), 'state_dict': state, 'meta': meta}, path)
    export_policy(state, model.config, path.with_suffix('.npz'), file_sha256(path), **meta)
    return path


def load_policy(path: str | Path) -> tuple[PolicyNet, dict]:
    """The policy saved by ``save_policy`` (float32, on the CPU, in eval mode) and its metadata."""
    ckpt = torch.load(Path(path), map_location='cpu', weights_only=True)
    model = PolicyNet(PolicyConfig(**ckpt['config']))
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in ckpt['state_dict'].items()})
    return model.eval(), ckpt.get('meta', {})
