"""Acting without torch: the encoder's ONNX export and the policy's numpy forward pass give torch's outputs."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from essg_common.files import file_sha256
from essg_policy.egomap import MAP_SHAPE
from essg_policy.encoder import VisualEncoder, load_encoder, save_encoder
from essg_policy.inference import load_inference_encoder, load_inference_policy
from essg_policy.models import PolicyConfig, PolicyNet, save_policy
from essg_policy.policies import OURS, OURS_HOUSES, OURS_V1, policy_checkpoint
from essg_policy.policy_node import default_models_dir
from essg_policy.vectorize import GSSG_DIM, LSSG_DIM
from essg_sim_bridge.actions import NUM_ACTIONS

SHIPPED_POLICIES = [policy_checkpoint(Path(), *OURS).stem, policy_checkpoint(Path(), *OURS_V1).stem,
                    policy_checkpoint(Path(), *OURS_HOUSES).stem,
                    'policy_lssg_gssg_map_dagger_ppo_c0.01']   # ours with a lower step cost (docs/policy.md)


def random_steps(rng: np.random.Generator, steps: int) -> list[dict]:
    return [{'feature': rng.normal(size=128).astype(np.float32) * 3,
             'lssg': rng.random(LSSG_DIM).astype(np.float32), 'gssg': rng.random(GSSG_DIM).astype(np.float32) * 2,
             'pose': rng.normal(size=4).astype(np.float32), 'prev_action': np.int64(rng.integers(NUM_ACTIONS + 1)),
             'map': rng.integers(0, 256, MAP_SHAPE).astype(np.uint8)}
            for _ in range(steps)]


def torch_logits(model: PolicyNet, steps: list[dict]) -> np.ndarray:
    """The whole sequence at once, as training sees it."""
    batch = {k: torch.as_tensor(np.stack([s[k] for s in steps]))[None] for k in steps[0]}
    with torch.no_grad():
        return model(batch)[0][0].numpy()


@pytest.mark.parametrize('variant', ['lssg_gssg', 'lssg', 'gssg', 'baseline', 'lstm_act_pose', 'lssg_gssg_map',
                                     'lssg_gssg_map_fact'])
def test_the_numpy_policy_steps_give_the_torch_networks_logits(variant, tmp_path):
    torch.manual_seed(1)
    model = PolicyNet(PolicyConfig.for_variant(variant)).eval()
    path = save_policy(model, tmp_path / 'policy.pt', name=variant)
    net = load_inference_policy(path)
    assert net.source_sha256 == file_sha256(path) and net.meta['name'] == variant   # the export beside it
    steps = random_steps(np.random.default_rng(0), 12)
    state, logits = None, []
    for s in steps:
        out, state = net.step(s, state)
        logits.append(out)
    assert np.allclose(np.stack(logits), torch_logits(model, steps), atol=1e-4)


def test_the_factorised_head_is_a_move_distribution_times_a_rotation_distribution():
    torch.manual_seed(4)
    model = PolicyNet(PolicyConfig.for_variant('lssg_gssg_map_fact')).eval()
    assert model.config.variant == 'lssg_gssg_map_fact' and model.head[-1].out_features == 9 + 3
    with torch.no_grad():
        joint = torch.softmax(torch.as_tensor(torch_logits(model, random_steps(np.random.default_rng(5), 4))), -1)
    grid = joint.reshape(4, 9, 3)                       # action index = move * 3 + rotation + 1
    moves, rotations = grid.sum(-1), grid.sum(-2)
    assert torch.allclose(grid, moves[:, :, None] * rotations[:, None, :], atol=1e-6)
    assert not torch.allclose(moves[0], torch.full((9,), 1 / 9), atol=1e-3)   # the heads are not uniform


def test_a_stale_policy_export_is_not_used(tmp_path):
    torch.manual_seed(2)
    path = save_policy(PolicyNet(), tmp_path / 'policy.pt')
    export = path.with_suffix('.npz').read_bytes()
    torch.manual_seed(3)
    model = PolicyNet().eval()
    save_policy(model, path)
    path.with_suffix('.npz').write_bytes(export)                  # the export of the first weights, now stale
    net = load_inference_policy(path)
    assert net.source_sha256 == ''                                # converted from the checkpoint instead
    steps = random_steps(np.random.default_rng(1), 3)
    state, last = None, None
    for s in steps:
        last, state = net.step(s, state)
    assert np.allclose(last, torch_logits(model, steps)[-1], atol=1e-4)


def test_the_committed_exports_are_of_the_committed_checkpoints():
    models = default_models_dir()
    for name in SHIPPED_POLICIES:
        assert load_inference_policy(models / f'{name}.pt').source_sha256 == file_sha256(models / f'{name}.pt')
    encoder = load_inference_encoder(models / 'encoder.pt')
    assert encoder.source_sha256 == file_sha256(models / 'encoder.pt')


def test_the_encoder_export_gives_the_torch_features(tmp_path):
    models = default_models_dir()
    thumbs = np.random.default_rng(2).integers(0, 256, size=(5, 96, 96, 3), dtype=np.uint8)
    with torch.no_grad():
        ref = load_encoder(models / 'encoder.pt').features(thumbs).numpy()
    assert np.allclose(load_inference_encoder(models / 'encoder.pt').features(thumbs), ref, atol=1e-3)
    # a checkpoint without an export beside it: exported once into the cache directory, keyed by its hash
    torch.manual_seed(4)
    fresh = VisualEncoder().eval()
    path = save_encoder(fresh, tmp_path / 'encoder.pt')
    path.with_suffix('.onnx').unlink()
    runtime = load_inference_encoder(path, cache_dir=tmp_path / 'cache')
    assert [p.name for p in (tmp_path / 'cache').iterdir()] == [f'encoder-{file_sha256(path)[:16]}.onnx']
    with torch.no_grad():
        ref = fresh.features(thumbs).numpy()
    assert np.allclose(runtime.encode(thumbs).astype(np.float32), ref, atol=2e-2 * max(1.0, np.abs(ref).max()))


def test_the_policy_node_acts_without_importing_torch():
    code = ('import sys; import numpy as np; '
            'from essg_policy.policy_node import default_models_dir, load_named_policy; '
            'from essg_policy.inference import load_inference_encoder; m = default_models_dir(); '
            'p = load_named_policy("ours", m); e = load_inference_encoder(m / "encoder.pt"); '
            'print(type(p.net).__name__, e.encode(np.zeros((1, 96, 96, 3), np.uint8)).shape, "torch" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ['NumpyPolicyNet', '(1,', '128)', 'False']
