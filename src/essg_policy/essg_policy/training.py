"""Imitation learning (eq. 1) and REINFORCE fine-tuning (eqs. 2-5) of the navigation model.

Both train on cached episodes (essg_policy.episode), so the observations are exactly the
node graph's: the same local graphs, fusion, vectorisation and reward. Runs are seeded,
show progress, checkpoint every epoch / update block, resume from the last checkpoint, and
write their curves (CSV + PNG) next to the checkpoints.
"""
from __future__ import annotations

import csv
import json
import math
import random
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from essg_common.files import atomic_path
from essg_policy.episode import CachedEpisode
from essg_policy.expert import Demonstration, expert_action
from essg_policy.models import PolicyConfig, PolicyNet, save_policy
from essg_policy.policies import observation_vectors

KEYS = ('feature', 'lssg', 'gssg', 'pose', 'prev_action')


@dataclass
class Sequence_:
    """One episode's network inputs (T steps) and the actions taken (targets)."""

    inputs: dict[str, np.ndarray]
    actions: np.ndarray


def save_sequences(path: Path, seqs: Sequence[Sequence_]) -> Path:
    """Write sequences as one .npz of plain arrays (steps concatenated, ``lengths`` to split them), atomically."""
    lengths = np.array([len(s.actions) for s in seqs], np.int64)
    arrays = {f'input_{k}': np.concatenate([s.inputs[k] for s in seqs]) if seqs else np.zeros(0) for k in KEYS}
    with atomic_path(path) as tmp:
        np.savez(tmp, lengths=lengths, actions=np.concatenate([s.actions for s in seqs]) if seqs else np.zeros(0),
                 **arrays)
    return path


def load_sequences(path: Path) -> list[Sequence_]:
    """The sequences of save_sequences (np.load without pickles: reading a file runs no code)."""
    with np.load(path, allow_pickle=False) as z:
        bounds = np.concatenate([[0], np.cumsum(z['lengths'])])
        inputs = {k: z[f'input_{k}'] for k in KEYS}
        actions = z['actions'].astype(np.int64)
    return [Sequence_({k: v[a:b] for k, v in inputs.items()}, actions[a:b]) for a, b in zip(bounds, bounds[1:])]


def demo_sequence(env: CachedEpisode, demo: Demonstration) -> Sequence_:
    """Replay a demonstration through the cached episode and record the inputs of every step."""
    obs = env.reset(demo.start)
    start = (obs.position, obs.yaw)
    steps = []
    for action in demo.actions:
        steps.append(observation_vectors(obs, start))
        obs, _, done = env.step(action)
        if done:
            break
    inputs = {k: np.stack([s[k] for s in steps]) for k in KEYS}
    return Sequence_(inputs, np.asarray(demo.actions[:len(steps)], np.int64))


def collate(seqs: Sequence[Sequence_]) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor]:
    """Pad to the longest sequence; mask (B, T) marks real steps."""
    T = max(len(s.actions) for s in seqs)
    batch = {}
    for k in KEYS:
        first = seqs[0].inputs[k]
        out = np.zeros((len(seqs), T) + first.shape[1:], first.dtype)
        for i, s in enumerate(seqs):
            out[i, :len(s.actions)] = s.inputs[k]
        batch[k] = torch.from_numpy(out)
    actions = torch.zeros(len(seqs), T, dtype=torch.long)
    mask = torch.zeros(len(seqs), T, dtype=torch.bool)
    for i, s in enumerate(seqs):
        actions[i, :len(s.actions)] = torch.from_numpy(s.actions)
        mask[i, :len(s.actions)] = True
    return batch, actions, mask


def sequence_log_probs(model: PolicyNet, seqs: Sequence[Sequence_]) -> tuple[torch.Tensor, torch.Tensor]:
    """log pi(a_t | history) (B, T) of the recorded actions, and the mask."""
    batch, actions, mask = collate(seqs)
    logits, _ = model(batch)
    logp = torch.log_softmax(logits, dim=-1).gather(-1, actions[..., None])[..., 0]
    return logp, mask


@dataclass
class TrainConfig:
    """How a policy is trained by imitation (epochs, batch size, Adam settings, seed)."""

    epochs: int = 30
    batch_size: int = 16
    lr: float = 1e-3
    seed: int = 0
    weight_decay: float = 1e-5


class Curves:
    """Rows of training figures, appended to CSV and drawn as PNG."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.rows: list[dict] = []
        if self.path.is_file():
            with open(self.path) as f:
                self.rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]

    def add(self, **row) -> None:
        """Append one row (column name -> value) and rewrite the CSV."""
        self.rows.append(row)
        with open(self.path, 'w', newline='') as f:
            writer = csv.DictWriter(f, fieldnames=list(self.rows[0]))
            writer.writeheader()
            writer.writerows(self.rows)

    def plot(self, x: str, ys: Sequence[str], title: str) -> Path:
        """Draw each of ``ys`` against ``x`` beside one another; returns the PNG's path (the CSV's, .png)."""
        import matplotlib  # noqa: PLC0415  heavy: matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt  # noqa: PLC0415  heavy: matplotlib
        fig, axes = plt.subplots(1, len(ys), figsize=(4.5 * len(ys), 3.5), squeeze=False)
        for ax, y in zip(axes[0], ys):
            ax.plot([r[x] for r in self.rows], [r[y] for r in self.rows])
            ax.set_xlabel(x)
            ax.set_ylabel(y)
            ax.grid(alpha=0.3)
        fig.suptitle(title)
        fig.tight_layout()
        out = self.path.with_suffix('.png')
        fig.savefig(out, dpi=100)
        plt.close(fig)
        return out


def _seed(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _resume(out: Path, model: nn.Module, optimizer) -> int:
    state = out / 'last.pt'
    if not state.is_file():
        return 0
    ckpt = torch.load(state, map_location='cpu', weights_only=True)   # tensors and plain values only
    model.load_state_dict(ckpt['model'])
    optimizer.load_state_dict(ckpt['optimizer'])
    torch.set_rng_state(ckpt['torch_rng'])
    kind, keys, pos, has_gauss, gauss = ckpt['numpy_rng']
    np.random.set_state((kind, np.asarray(keys, np.uint32), pos, has_gauss, gauss))
    version, internal, python_gauss = ckpt['python_rng']
    random.setstate((version, tuple(internal), python_gauss))
    return int(ckpt['progress'])


def _save_state(out: Path, model: nn.Module, optimizer, progress: int) -> None:
    with atomic_path(out / 'last.pt') as tmp:
        torch.save({'model': model.state_dict(), 'optimizer': optimizer.state_dict(), 'progress': progress,
                    'torch_rng': torch.get_rng_state(), 'numpy_rng': _numpy_rng_state(),
                    'python_rng': list(random.getstate())}, tmp)


def _numpy_rng_state() -> list:
    """numpy's global RNG state as plain values (a weights_only checkpoint holds no numpy arrays)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    return [kind, torch.from_numpy(keys.astype(np.int64)), int(pos), int(has_gauss), float(gauss)]


def imitation(train: list[Sequence_], val: list[Sequence_], config: PolicyConfig, out: Path,
              tc: TrainConfig | None = None, name: str = '', init: PolicyNet | None = None) -> Path:
    """Behaviour cloning with the loss of eq. 1; keeps the checkpoint with the best validation loss.

    ``init``: start from these weights (a DAgger round continues the previous round's model).
    """
    tc = tc or TrainConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _seed(tc.seed)
    model = PolicyNet(config)
    if init is not None:
        model.load_state_dict(init.state_dict())
    optimizer = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    start = _resume(out, model, optimizer)
    curves = Curves(out / 'il_curves.csv')
    best = min((r['val_loss'] for r in curves.rows), default=math.inf)
    for epoch in tqdm(range(start, tc.epochs), desc=f'IL {name or config.variant}', initial=start,
                      total=tc.epochs, unit='epoch'):
        model.train()
        order = np.random.permutation(len(train))
        losses = []
        for i in range(0, len(order), tc.batch_size):
            logp, mask = sequence_log_probs(model, [train[j] for j in order[i:i + tc.batch_size]])
            loss = -(logp * mask).sum() / mask.sum()     # eq. 1, averaged over steps
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            optimizer.step()
            losses.append(loss.item())
        val_loss, val_acc = evaluate_imitation(model, val)
        curves.add(epoch=epoch + 1, train_loss=float(np.mean(losses)), val_loss=val_loss, val_accuracy=val_acc)
        if val_loss < best:
            best = val_loss
            save_policy(model, out / 'il_best.pt', name=name or config.variant, stage='il', epoch=epoch + 1,
                        val_loss=val_loss)
        _save_state(out, model, optimizer, epoch + 1)
    curves.plot('epoch', ['train_loss', 'val_loss', 'val_accuracy'], f'imitation: {name or config.variant}')
    return out / 'il_best.pt'


@torch.no_grad()
def evaluate_imitation(model: PolicyNet, seqs: list[Sequence_], batch: int = 64) -> tuple[float, float]:
    """Mean negative log-likelihood and accuracy of the recorded actions of ``seqs`` (per step)."""
    model.eval()
    total = correct = nll = 0.0
    for i in range(0, len(seqs), batch):
        chunk = seqs[i:i + batch]
        b, actions, mask = collate(chunk)
        logits, _ = model(b)
        logp = torch.log_softmax(logits, -1)
        nll += float(-(logp.gather(-1, actions[..., None])[..., 0] * mask).sum())
        correct += float(((logits.argmax(-1) == actions) & mask).sum())
        total += float(mask.sum())
    return nll / max(total, 1), correct / max(total, 1)


@dataclass
class RLConfig:
    """How a policy is trained by REINFORCE (updates, episodes per update, SGD settings, discount,
    entropy bonus, seed, step budget)."""

    updates: int = 200
    episodes_per_update: int = 16
    lr: float = 1e-4            # the paper's SGD learning rate
    momentum: float = 0.9
    gamma: float = 0.99         # eq. 5
    entropy: float = 0.01
    seed: int = 0
    max_steps: int = 40


def discounted_returns(rewards: Sequence[float], gamma: float) -> np.ndarray:
    """R_t = r_t + sum_{t' > t} gamma^(t'-t) r_t' (eq. 5)."""
    out = np.zeros(len(rewards))
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def rollout(model: PolicyNet, env: CachedEpisode, start: int, generator: torch.Generator,
            greedy: bool = False, expert: Callable[[CachedEpisode], int] | None = None,
            beta: float = 0.0) -> tuple[Sequence_, list[float]]:
    """Sample an episode with the current model; return its inputs/actions and rewards.

    With ``expert`` (DAgger), the recorded action of every step is the expert's label for the
    state the episode is in, and the expert's action is also the one executed with
    probability ``beta`` (the model's otherwise).
    """
    model.eval()
    obs = env.reset(start)
    origin = (obs.position, obs.yaw)
    steps, actions, rewards, state, done = [], [], [], None, False
    with torch.no_grad():
        while not done:
            vec = observation_vectors(obs, origin)
            logits, state = model({k: torch.as_tensor(v)[None, None] for k, v in vec.items()}, state)
            probs = torch.softmax(logits[0, -1], 0)
            action = int(probs.argmax()) if greedy else int(torch.multinomial(probs, 1, generator=generator))
            label = action if expert is None else expert(env)
            if expert is not None and float(torch.rand(1, generator=generator)) < beta:
                action = label
            steps.append(vec)
            actions.append(label)
            obs, reward, done = env.step(action)
            rewards.append(reward)
    inputs = {k: np.stack([s[k] for s in steps]) for k in KEYS}
    return Sequence_(inputs, np.asarray(actions, np.int64)), rewards


class ExpertLabeler:
    """The expert's action for the state of a cached episode (its viewpoint and what it has seen).

    Called once per step, before the step's action: it accumulates the objects seen along the
    episode itself (the episode's first call, at t = 0, starts a new one).
    """

    def __init__(self, transitions: np.ndarray, visible: Sequence[frozenset]):
        self.transitions, self.visible = transitions, visible
        self.seen: set = set()

    def __call__(self, env: CachedEpisode) -> int:
        """The expert's action at the episode's current viewpoint, given what the episode has seen."""
        if env.t == 0:
            self.seen = set()
        self.seen |= self.visible[env.v]
        return expert_action(self.transitions, self.visible, env.v, self.seen)


Sampler = Callable[[PolicyNet, int, random.Random], list[tuple[Sequence_, list[float]]]]


def reinforce(model: PolicyNet, sample: Sampler, out: Path, rc: RLConfig | None = None, name: str = '',
              validate: Callable[[PolicyNet], dict] | None = None, validate_every: int = 25) -> Path:
    """REINFORCE with the reward of eqs. 2-5 (normalised advantages, an entropy bonus).

    ``sample(model, update, rng)`` plays the update's ``rc.episodes_per_update`` episodes with the
    current model (their starts drawn from ``rng``, seeded per update so that a resumed run goes on
    the same way) and returns each one's inputs, actions and rewards.
    """
    rc = rc or RLConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _seed(rc.seed)
    optimizer = torch.optim.SGD(model.parameters(), lr=rc.lr, momentum=rc.momentum)
    done_updates = _resume(out, model, optimizer)
    curves = Curves(out / 'rl_curves.csv')
    pick = random.Random(rc.seed * 7919 + done_updates)
    best = max((r.get('val_score', -math.inf) for r in curves.rows), default=-math.inf)
    for update in tqdm(range(done_updates, rc.updates), desc=f'RL {name or model.config.variant}',
                       initial=done_updates, total=rc.updates, unit='update'):
        seqs, returns, totals, lengths = [], [], [], []
        for seq, rewards in sample(model, update, pick):
            seqs.append(seq)
            returns.append(discounted_returns(rewards, rc.gamma))
            totals.append(sum(rewards))
            lengths.append(len(rewards))
        model.train()
        batch, actions, mask = collate(seqs)
        logits, _ = model(batch)
        log_pi = torch.log_softmax(logits, -1)
        logp = log_pi.gather(-1, actions[..., None])[..., 0]
        entropy = -(log_pi.exp() * log_pi).sum(-1)
        R = torch.zeros_like(logp)
        for i, r in enumerate(returns):
            R[i, :len(r)] = torch.from_numpy(r).float()
        flat = R[mask]
        adv = (R - flat.mean()) / (flat.std() + 1e-8)
        loss = -((logp * adv + rc.entropy * entropy) * mask).sum() / mask.sum()
        optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        optimizer.step()
        row = {'update': update + 1, 'return': float(np.mean(totals)), 'steps': float(np.mean(lengths)),
               'loss': loss.item()}
        if validate is not None and ((update + 1) % validate_every == 0 or update + 1 == rc.updates):
            row.update(validate(model))
            if row.get('val_score', -math.inf) > best:
                best = row['val_score']
                save_policy(model, out / 'rl_best.pt', name=name or model.config.variant, stage='rl',
                            update=update + 1, **{k: v for k, v in row.items() if k.startswith('val_')})
        curves.add(**{k: row.get(k, math.nan) for k in ('update', 'return', 'steps', 'loss', 'val_score')})
        _save_state(out, model, optimizer, update + 1)
    save_policy(model, out / 'rl_last.pt', name=name or model.config.variant, stage='rl', update=rc.updates)
    curves.plot('update', ['return', 'steps', 'val_score'], f'REINFORCE: {name or model.config.variant}')
    return out / 'rl_best.pt' if (out / 'rl_best.pt').is_file() else out / 'rl_last.pt'


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path`` as indented JSON (dataclasses as dicts, anything else as its str)."""
    Path(path).write_text(json.dumps(data, indent=1,
                                     default=lambda o: asdict(o) if hasattr(o, '__dataclass_fields__') else str(o)))
