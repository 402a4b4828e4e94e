"""The policy's visual encoder: our ResNet-18 blocks are torchvision's, bit for bit, without importing it
(acting imports neither: test_inference)."""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from essg_policy.encoder import load_encoder, resnet18_trunk


def torchvision_trunk() -> nn.Sequential:
    """The trunk of torchvision's BasicBlock (what the encoder was built of before it had its own)."""
    from torchvision.models.resnet import BasicBlock
    return resnet18_trunk(block=BasicBlock)


def test_the_trunk_is_torchvisions_resnet18_to_the_bit():
    torch.manual_seed(3)
    ours = resnet18_trunk()
    torch.manual_seed(3)
    theirs = torchvision_trunk()
    # same parameters in the same order, drawn from the seeded generator in the same order (training reproduces)
    mine, ref = ours.state_dict(), theirs.state_dict()
    assert list(mine) == list(ref)
    assert all(torch.equal(mine[k], ref[k]) for k in ref)
    x = torch.from_numpy(np.random.default_rng(0).normal(size=(4, 3, 64, 64)).astype(np.float32))
    for mode in (True, False):          # batch statistics (training) and running statistics (eval)
        ours.train(mode)
        theirs.train(mode)
        with torch.no_grad():
            assert torch.equal(ours(x), theirs(x))


def test_the_shipped_encoder_loads_into_the_trunk():
    from essg_policy.policy_node import default_models_dir
    model = load_encoder(default_models_dir() / 'encoder.pt')
    thumbs = np.random.default_rng(1).integers(0, 256, size=(2, 96, 96, 3), dtype=np.uint8)
    with torch.no_grad():
        features = model.features(thumbs)
    assert features.shape == (2, 128) and torch.isfinite(features).all()
