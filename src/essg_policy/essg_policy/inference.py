"""The policy's two networks for acting, without torch: the visual encoder on onnxruntime, the Fig. 4 model in numpy.

``VisualEncoder`` (essg_policy.encoder) and ``PolicyNet`` (essg_policy.models) are the networks:
their definitions, training and ``.pt`` checkpoints, in torch. Acting (the policy node, evaluation,
the feature cache) runs their exports, written by save_encoder / save_policy beside the checkpoint
with its sha256: ``encoder.onnx`` (convolutions: onnxruntime, 1.1 ms per thumbnail against 3.9 ms
in torch and 5.8 ms in numpy, one thread) and ``policy_*.npz`` (two small LSTMs and an MLP, one step
at a time: numpy). So a process that acts never imports torch, whose import cost the policy node
2.6 s of its 3.8 s start-up and 650 MB. test_inference checks that both give torch's features and
logits.
"""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from essg_common.files import file_sha256, load_export, plain_arrays, read_arrays, write_arrays
from essg_common.onnx_models import cpu_session, session_metadata
from essg_policy.policy_config import PolicyConfig
from essg_sim_bridge.actions import NUM_MOVES

POLICY_FORMAT = 'essg-policy-numpy-1'
FEATURE_DIM = 128


class WeightsError(ValueError):
    """A weights file that is not an export of this kind of network."""


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))    # no overflow for large |x|, unlike 1 / (1 + exp(-x))


# ---------------------------------------------------------------------------------------------- encoder

class EncoderRuntime:
    """The visual encoder's ONNX export: (B, S, S, 3) uint8 thumbnails -> (B, 128) features."""

    def __init__(self, path: str | Path, threads: int = 1):
        self.session = cpu_session(path, threads, WeightsError)
        self.source_sha256 = session_metadata(self.session).get('checkpoint_sha256', '')
        self.input = self.session.get_inputs()[0].name

    def features(self, thumbs: np.ndarray) -> np.ndarray:
        """(B, 128) float32 features (VisualEncoder.features)."""
        return self.session.run(None, {self.input: np.ascontiguousarray(thumbs, np.uint8)})[0]

    def encode(self, thumbs: np.ndarray, batch: int = 64) -> np.ndarray:
        """(V, 128) float16 features of (V, S, S, 3) thumbnails: what the cache stores and the node feeds."""
        out = [self.features(thumbs[i:i + batch]).astype(np.float16) for i in range(0, len(thumbs), batch)]
        return np.concatenate(out) if out else np.zeros((0, FEATURE_DIM), np.float16)


def load_inference_encoder(path: str | Path, threads: int = 1, cache_dir: Path | None = None) -> EncoderRuntime:
    """The encoder of a checkpoint (or its ``.onnx`` export) for acting: the export beside it when current,
    else exported once from it into ``cache_dir`` (default ``~/.cache/essg``), keyed by its sha256."""
    def convert(checkpoint: Path) -> EncoderRuntime:
        from essg_policy.encoder import export_encoder, load_encoder  # noqa: PLC0415  heavy: torch
        digest = file_sha256(checkpoint)
        target = (Path(cache_dir) if cache_dir else Path.home() / '.cache' / 'essg') / f'encoder-{digest[:16]}.onnx'
        if not target.is_file():
            export_encoder(load_encoder(checkpoint), target, digest)
        return EncoderRuntime(target, threads)
    return load_export(path, lambda p: EncoderRuntime(p, threads), convert, WeightsError, suffix='.onnx')


# ---------------------------------------------------------------------------------------------- policy

def _lstm_layers(a: dict[str, np.ndarray], prefix: str, layers: int) -> list[tuple]:
    """(W_ih.T, W_hh.T, b_ih + b_hh) of each layer of a torch LSTM (gates in torch's order i, f, g, o)."""
    def t(name: str) -> np.ndarray:
        return np.ascontiguousarray(a[name].T)
    return [(t(f'{prefix}.weight_ih_l{i}'), t(f'{prefix}.weight_hh_l{i}'),
             a[f'{prefix}.bias_ih_l{i}'] + a[f'{prefix}.bias_hh_l{i}']) for i in range(layers)]


def _lstm_step(x: np.ndarray, layers: list, state: list | None) -> tuple[np.ndarray, list]:
    """One time step of a stacked LSTM: its top output and the new (h, c) of every layer."""
    new_state = []
    for i, (w_ih, w_hh, bias) in enumerate(layers):
        h, c = state[i] if state is not None else (np.zeros(w_hh.shape[0], np.float32),) * 2
        gates = x @ w_ih + h @ w_hh + bias
        i_gate, f_gate, g_gate, o_gate = np.split(gates, 4)
        c = _sigmoid(f_gate) * c + _sigmoid(i_gate) * np.tanh(g_gate)
        h = _sigmoid(o_gate) * np.tanh(c)
        new_state.append((h, c))
        x = h
    return x, new_state


def _conv2d(x: np.ndarray, weight: np.ndarray, bias: np.ndarray, stride: int = 2) -> np.ndarray:
    """torch's Conv2d (kernel k, padding k // 2, ``stride``) of one (C, H, W) input, by im2col."""
    k = weight.shape[-1]
    padded = np.pad(x, ((0, 0), (k // 2, k // 2), (k // 2, k // 2)))
    cols = np.lib.stride_tricks.sliding_window_view(padded, (k, k), axis=(1, 2))[:, ::stride, ::stride]
    c, h, w = cols.shape[:3]
    out = cols.transpose(1, 2, 0, 3, 4).reshape(h * w, c * k * k) @ weight.reshape(len(weight), -1).T + bias
    return np.ascontiguousarray(out.T.reshape(len(weight), h, w))


def _map_features(egomap: np.ndarray, layers: list) -> np.ndarray:
    """models.map_encoder's forward pass of one (C, H, W) uint8 map."""
    (w1, b1), (w2, b2), (w3, b3) = layers
    x = np.asarray(egomap, np.float32) / np.float32(255.0)
    x = np.maximum(_conv2d(x, w1, b1), 0.0)
    x = np.maximum(_conv2d(x, w2, b2), 0.0)
    return np.maximum(x.ravel() @ w3 + b3, 0.0)


class NumpyPolicyNet:
    """PolicyNet's forward pass one step at a time: the step's input vectors -> (27,) logits, new state."""

    def __init__(self, config: PolicyConfig, arrays: dict[str, np.ndarray], source_sha256: str = '', meta=None):
        self.config, self.source_sha256, self.meta = config, source_sha256, dict(meta or {})
        a = {k: np.asarray(v, np.float32) for k, v in arrays.items() if not k.endswith('num_batches_tracked')}
        self.rgb = (np.ascontiguousarray(a['rgb.0.weight'].T), a['rgb.0.bias'])
        self.action = a['action.weight']
        self.lssg = _lstm_layers(a, 'lssg_lstm', 1) if config.use_lssg else None
        self.gssg = _lstm_layers(a, 'gssg_lstm', 1) if config.use_gssg else None
        self.pose = (np.ascontiguousarray(a['pose.0.weight'].T), a['pose.0.bias']) if config.use_pose else None
        self.map = [(a['map_net.0.weight'], a['map_net.0.bias']), (a['map_net.2.weight'], a['map_net.2.bias']),
                    (np.ascontiguousarray(a['map_net.5.weight'].T), a['map_net.5.bias'])] if config.use_map else None
        self.core = _lstm_layers(a, 'core', 2)
        self.head = [(np.ascontiguousarray(a[f'head.{i}.weight'].T), a[f'head.{i}.bias']) for i in (0, 2)]

    def step(self, vectors: dict[str, np.ndarray], state: dict | None) -> tuple[np.ndarray, dict]:
        """``vectors``: one step's inputs (essg_policy.policies.observation_vectors); ``state``: the last
        step's (None at the first)."""
        state = state or {}
        rgb = np.maximum(vectors['feature'] @ self.rgb[0] + self.rgb[1], 0.0)
        parts = [rgb, self.action[int(vectors['prev_action'])]]
        new_state = {}
        for key, layers in (('lssg', self.lssg), ('gssg', self.gssg)):
            if layers is not None:
                out, new_state[key] = _lstm_step(vectors[key], layers, state.get(key))
                parts.append(out)
        if self.pose is not None:
            parts.append(np.maximum(vectors['pose'] @ self.pose[0] + self.pose[1], 0.0))
        if self.map is not None:
            parts.append(_map_features(vectors['map'], self.map))
        out, new_state['core'] = _lstm_step(np.concatenate(parts).astype(np.float32), self.core, state.get('core'))
        (w1, b1), (w2, b2) = self.head
        logits = np.maximum(out @ w1 + b1, 0.0) @ w2 + b2
        if self.config.factorised:   # move + rotation logits, as PolicyNet.forward
            logits = (logits[:NUM_MOVES, None] + logits[None, NUM_MOVES:]).ravel()
        return logits, new_state

    @classmethod
    def load(cls, path: str | Path) -> NumpyPolicyNet:
        """Read an exported policy; WeightsError when it is not one."""
        a = read_arrays(path, WeightsError, 'policy weights', POLICY_FORMAT)
        try:
            config = PolicyConfig(**json.loads(str(a.pop('config'))))
            meta = json.loads(str(a.pop('meta')))
        except (KeyError, TypeError, ValueError) as exc:
            raise WeightsError(f'policy weights {path}: no usable config: {exc}') from None
        source = str(a.pop('source_sha256'))
        del a['format']
        try:
            return cls(config, a, source, meta)
        except KeyError as exc:
            raise WeightsError(f'policy weights {path}: no array {exc} for its config') from None


def export_policy(state_dict: dict, config: PolicyConfig, path: str | Path, source_sha256: str = '', **meta) -> Path:
    """Write a PolicyNet state dict (its dtype kept: the committed float16 stays float16) as NumpyPolicyNet loads."""
    return write_arrays(path, POLICY_FORMAT, state_dict, source_sha256=source_sha256,
                        config=json.dumps(asdict(config)), meta=json.dumps(meta))


def load_inference_policy(path: str | Path) -> NumpyPolicyNet:
    """The policy of a checkpoint (or its export) for acting: its current export, else converted from it."""
    def convert(checkpoint: Path) -> NumpyPolicyNet:
        from essg_policy.models import load_policy  # noqa: PLC0415  heavy: torch (no current export only)
        model, meta = load_policy(checkpoint)
        return NumpyPolicyNet(model.config, plain_arrays(model.state_dict()), meta=meta)
    return load_export(path, NumpyPolicyNet.load, convert, WeightsError)
