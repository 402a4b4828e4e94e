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
from essg_policy.policies import ActingRules, EpisodeInputs, episode_acting
from essg_sim_bridge.actions import STOP

KEYS = ('feature', 'lssg', 'gssg', 'pose', 'prev_action', 'map')   # 'map': with the egocentric map only


@dataclass
class Sequence_:
    """One episode's network inputs (T steps) and the actions taken (targets); ``acted`` (T,) bools: the steps
    whose action the network chose (None: all; a fine-tune with the frontier hand-over marks the explorer's off)."""

    inputs: dict[str, np.ndarray]
    actions: np.ndarray
    acted: np.ndarray | None = None


def save_sequences(path: Path, seqs: Sequence[Sequence_]) -> Path:
    """Write sequences as one .npz of plain arrays (steps concatenated, ``lengths`` to split them), atomically."""
    lengths = np.array([len(s.actions) for s in seqs], np.int64)
    arrays = {f'input_{k}': np.concatenate([s.inputs[k] for s in seqs]) if seqs else np.zeros(0)
              for k in common_keys(seqs)}
    with atomic_path(path) as tmp:
        np.savez(tmp, lengths=lengths, actions=np.concatenate([s.actions for s in seqs]) if seqs else np.zeros(0),
                 **arrays)
    return path


def load_sequences(path: Path) -> list[Sequence_]:
    """The sequences of save_sequences (np.load without pickles: reading a file runs no code)."""
    with np.load(path, allow_pickle=False) as z:
        bounds = np.concatenate([[0], np.cumsum(z['lengths'])])
        inputs = {k: z[f'input_{k}'] for k in KEYS if f'input_{k}' in z}
        actions = z['actions'].astype(np.int64)
    return [Sequence_({k: v[a:b] for k, v in inputs.items()}, actions[a:b]) for a, b in zip(bounds, bounds[1:])]


def common_keys(seqs: Sequence[Sequence_]) -> list[str]:
    """The input names every one of ``seqs`` has (a demonstration has the map, a map-less model's rollout not)."""
    return [k for k in KEYS if all(k in s.inputs for s in seqs)]


def demo_sequence(env: CachedEpisode, demo: Demonstration) -> Sequence_:
    """Replay a demonstration through the cached episode and record the inputs of every step (the map too:
    the demonstrations' inputs are computed once for every variant)."""
    obs = env.reset(demo.start)
    inputs_of = EpisodeInputs(use_map=True)
    steps = []
    for action in demo.actions:
        steps.append(inputs_of(obs))
        obs, _, done = env.step(action)
        if done:
            break
    inputs = {k: np.stack([s[k] for s in steps]) for k in steps[0]}
    return Sequence_(inputs, np.asarray(demo.actions[:len(steps)], np.int64))


def collate(seqs: Sequence[Sequence_]) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor]:
    """Pad to the longest sequence; mask (B, T) marks real steps."""
    T = max(len(s.actions) for s in seqs)
    batch = {}
    for k in common_keys(seqs):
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


def acted_mask(seqs: Sequence[Sequence_], mask: torch.Tensor) -> torch.Tensor:
    """``mask`` (B, T) of collate without the steps the network did not choose (Sequence_.acted)."""
    if all(s.acted is None for s in seqs):
        return mask
    out = mask.clone()
    for i, s in enumerate(seqs):
        if s.acted is not None:
            out[i, :len(s.actions)] &= torch.from_numpy(np.asarray(s.acted, bool))
    return out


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
    """How a policy is fine-tuned by reinforcement: REINFORCE (the paper's: SGD with momentum) or PPO
    (Adam, GAE, a clipped surrogate; issue 15), its updates, episodes per update, discount, entropy
    bonus, seed and step budget."""

    updates: int = 200
    episodes_per_update: int = 16
    lr: float = 1e-4            # the paper's SGD learning rate
    momentum: float = 0.9
    gamma: float = 0.99         # eq. 5
    entropy: float = 0.01
    seed: int = 0
    max_steps: int = 40
    algorithm: str = 'reinforce'   # or 'ppo'
    ppo_lr: float = 1e-4        # Adam; small, for a policy that starts from imitation
    gae_lambda: float = 0.95
    clip: float = 0.2
    ppo_epochs: int = 4         # passes over each update's episodes
    value_coef: float = 0.5
    step_cost: float = 0.0      # charged per action on top of the paper's rho: a price for not stopping
    step_cost_budget: int = 0   # > 0: the cost per action is step_cost x this / the episode's step budget
    step_cost_own_steps: bool = False   # the step cost on the network's own steps only (Sequence_.acted)

    def __post_init__(self):
        if self.algorithm not in ('reinforce', 'ppo'):
            raise ValueError(f"algorithm must be 'reinforce' or 'ppo', got {self.algorithm!r}")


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
            beta: float = 0.0, rules: ActingRules | None = None) -> tuple[Sequence_, list[float]]:
    """Sample an episode with the current model; return its inputs/actions and rewards.

    With ``expert`` (DAgger), the recorded action of every step is the expert's label for the
    state the episode is in, and the expert's action is also the one executed with
    probability ``beta`` (the model's otherwise). With ``rules`` that have the frontier hand-over
    (a fine-tune with the hand-over in the loop), the explorer drives as it does when acting; the
    steps it drives are recorded with its action and marked in ``Sequence_.acted``.
    """
    model.eval()
    obs = env.reset(start)
    inputs_of, handover = episode_acting(model.config.use_map, rules)
    steps, actions, acted, rewards, state, done = [], [], [], [], None, False
    with torch.no_grad():
        while not done:
            vec = inputs_of(obs)
            logits, state = model({k: torch.as_tensor(v)[None, None] for k, v in vec.items()}, state)
            probs = torch.softmax(logits[0, -1], 0)
            action = int(probs.argmax()) if greedy else int(torch.multinomial(probs, 1, generator=generator))
            label = action if expert is None else expert(env)
            if expert is not None and float(torch.rand(1, generator=generator)) < beta:
                action = label
            if handover is not None:
                proposed, action = action, handover.act(obs, action)
                label = label if expert is not None else action
                acted.append(proposed == STOP or not handover.driving)   # the explorer's steps: not the network's
            steps.append(vec)
            actions.append(label)
            obs, reward, done = env.step(action)
            rewards.append(reward)
    inputs = {k: np.stack([s[k] for s in steps]) for k in steps[0]}
    return Sequence_(inputs, np.asarray(actions, np.int64), np.asarray(acted, bool) if handover else None), rewards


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


# an update's episodes: (inputs and actions, rewards) or (inputs and actions, rewards, the episode's step budget)
Sampler = Callable[[PolicyNet, int, random.Random], list[tuple]]


def gae(rewards: Sequence[float], values: np.ndarray, gamma: float, lam: float) -> np.ndarray:
    """Generalised advantage estimates (Schulman et al. 2016) of one episode; the value after its last
    step is 0 (the episode ends there: a stop or the budget)."""
    out = np.zeros(len(rewards))
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        after = values[t + 1] if t + 1 < len(rewards) else 0.0
        running = rewards[t] + gamma * after - values[t] + gamma * lam * running
        out[t] = running
    return out


class Critic(nn.Module):
    """PPO's state value from the policy's core output, detached: the critic learns beside the imitated
    policy without changing its features."""

    def __init__(self, hidden: int):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(hidden, 128), nn.ReLU(), nn.Linear(128, 1))

    def forward(self, core: torch.Tensor) -> torch.Tensor:
        """(B, T, hidden) -> (B, T) values."""
        return self.net(core.detach())[..., 0]


def _padded(rows: Sequence[np.ndarray], like: torch.Tensor) -> torch.Tensor:
    out = torch.zeros_like(like)
    for i, r in enumerate(rows):
        out[i, :len(r)] = torch.as_tensor(np.asarray(r), dtype=out.dtype)
    return out


def _action_log_probs(logits: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """log pi(a_t) (B, T) of ``actions`` under ``logits`` (B, T, 27), and the policy's entropy (B, T)."""
    log_pi = torch.log_softmax(logits, -1)
    return log_pi.gather(-1, actions[..., None])[..., 0], -(log_pi.exp() * log_pi).sum(-1)


def _reinforce_step(model: PolicyNet, seqs: list, rewards: list, rc: RLConfig, optimizer) -> float:
    """One REINFORCE update (eq. 5's returns, normalised per batch as the baseline, an entropy bonus)."""
    model.train()
    batch, actions, steps = collate(seqs)
    mask = acted_mask(seqs, steps)   # the hand-over's steps: part of the returns, not of the gradient
    logits, _ = model(batch)
    logp, entropy = _action_log_probs(logits, actions)
    R = _padded([discounted_returns(r, rc.gamma) for r in rewards], logp)
    flat = R[mask] if mask.any() else R[steps]
    adv = (R - flat.mean()) / (flat.std() + 1e-8)
    loss = -((logp * adv + rc.entropy * entropy) * mask).sum() / mask.sum().clamp(min=1)
    optimizer.zero_grad()
    loss.backward()
    nn.utils.clip_grad_norm_(model.parameters(), 5.0)
    optimizer.step()
    return loss.item()


def _ppo_step(model: PolicyNet, critic: Critic, seqs: list, rewards: list, rc: RLConfig, optimizer) -> float:
    """One PPO update: GAE advantages from the critic, then ``ppo_epochs`` passes of the clipped surrogate,
    the value loss and the entropy bonus over the update's episodes."""
    batch, actions, mask = collate(seqs)
    model.eval()
    with torch.no_grad():
        core, _ = model.trunk(batch)
        old_logp, _ = _action_log_probs(model.logits(core), actions)
        values = critic(core)
    adv = _padded([gae(r, values[i, :len(r)].numpy(), rc.gamma, rc.gae_lambda) for i, r in enumerate(rewards)],
                  old_logp)
    returns = adv + values
    acted = acted_mask(seqs, mask)   # the hand-over's steps: in the advantages and the values, not the surrogate
    flat = adv[acted] if acted.any() else adv[mask]
    adv = (adv - flat.mean()) / (flat.std() + 1e-8)
    n, n_acted = mask.sum(), acted.sum().clamp(min=1)
    model.train()
    for _ in range(rc.ppo_epochs):
        core, _ = model.trunk(batch)
        logp, entropy = _action_log_probs(model.logits(core), actions)
        ratio = torch.exp(logp - old_logp)
        surrogate = torch.minimum(ratio * adv, torch.clamp(ratio, 1 - rc.clip, 1 + rc.clip) * adv)
        value_loss = (critic(core) - returns) ** 2
        policy_loss = (-(surrogate + rc.entropy * entropy) * acted).sum() / n_acted
        loss = policy_loss + rc.value_coef * (value_loss * mask).sum() / n
        optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(list(model.parameters()) + list(critic.parameters()), 5.0)
        optimizer.step()
    return loss.item()


def reinforce(model: PolicyNet, sample: Sampler, out: Path, rc: RLConfig | None = None, name: str = '',
              validate: Callable[[PolicyNet], dict] | None = None, validate_every: int = 25) -> Path:
    """Reinforcement fine-tuning with the reward of eqs. 2-5: REINFORCE (normalised advantages, an entropy
    bonus; the paper's) or PPO (``rc.algorithm``).

    ``sample(model, update, rng)`` plays the update's ``rc.episodes_per_update`` episodes with the
    current model (their starts drawn from ``rng``, seeded per update so that a resumed run goes on
    the same way) and returns each one's inputs, actions and rewards.
    """
    rc = rc or RLConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _seed(rc.seed)
    if rc.algorithm == 'ppo':
        critic = Critic(model.config.hidden)
        learner: nn.Module = nn.ModuleDict({'policy': model, 'critic': critic})
        optimizer = torch.optim.Adam(learner.parameters(), lr=rc.ppo_lr)
    else:
        learner = model
        optimizer = torch.optim.SGD(model.parameters(), lr=rc.lr, momentum=rc.momentum)
    done_updates = _resume(out, learner, optimizer)
    curves = Curves(out / 'rl_curves.csv')
    pick = random.Random(rc.seed * 7919 + done_updates)
    best = max((r.get('val_score', -math.inf) for r in curves.rows), default=-math.inf)
    for update in tqdm(range(done_updates, rc.updates), desc=f'RL {name or model.config.variant}',
                       initial=done_updates, total=rc.updates, unit='update'):
        episodes = sample(model, update, pick)
        seqs = [episode[0] for episode in episodes]
        rewards = [_priced_rewards(rc, episode) for episode in episodes]
        if rc.algorithm == 'ppo':
            loss = _ppo_step(model, critic, seqs, rewards, rc, optimizer)
        else:
            loss = _reinforce_step(model, seqs, rewards, rc, optimizer)
        row = {'update': update + 1, 'return': float(np.mean([sum(r) for r in rewards])),
               'steps': float(np.mean([len(r) for r in rewards])), 'loss': loss}
        if validate is not None and ((update + 1) % validate_every == 0 or update + 1 == rc.updates):
            row.update(validate(model))
            if row.get('val_score', -math.inf) > best:
                best = row['val_score']
                save_policy(model, out / 'rl_best.pt', name=name or model.config.variant, stage='rl',
                            update=update + 1, **{k: v for k, v in row.items() if k.startswith('val_')})
        curves.add(**{k: row.get(k, math.nan) for k in ('update', 'return', 'steps', 'loss', 'val_score')})
        _save_state(out, learner, optimizer, update + 1)
    save_policy(model, out / 'rl_last.pt', name=name or model.config.variant, stage='rl', update=rc.updates)
    curves.plot('update', ['return', 'steps', 'val_score'], f'{rc.algorithm.upper()}: {name or model.config.variant}')
    return out / 'rl_best.pt' if (out / 'rl_best.pt').is_file() else out / 'rl_last.pt'


def _step_price(rc: RLConfig, episode: tuple) -> float:
    """What one action of a sampled (sequence, rewards[, step budget]) episode costs beyond rho: the step
    cost, or with ``step_cost_budget`` that cost scaled to the episode's budget (a house's 200 steps cost
    what a room's 40 do, so a long budget is not a reason to stop early)."""
    if rc.step_cost_budget and len(episode) > 2:
        return rc.step_cost * rc.step_cost_budget / episode[2]
    return rc.step_cost


def _priced_rewards(rc: RLConfig, episode: tuple) -> list[float]:
    """The episode's rewards less the step price of each action; with ``step_cost_own_steps`` the
    hand-over's steps (Sequence_.acted False) pay rho alone."""
    price, acted = _step_price(rc, episode), episode[0].acted
    if not rc.step_cost_own_steps or acted is None:
        return [x - price for x in episode[1]]
    return [x - (price if own else 0.0) for x, own in zip(episode[1], acted)]


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path`` as indented JSON (dataclasses as dicts, anything else as its str)."""
    Path(path).write_text(json.dumps(data, indent=1,
                                     default=lambda o: asdict(o) if hasattr(o, '__dataclass_fields__') else str(o)))
