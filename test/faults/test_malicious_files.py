"""Files from users are data, never code: every model and data loader refuses a crafted pickle."""
import os

import numpy as np
import pytest
import torch


class Payload:
    """Unpickling this runs os.system: what a malicious checkpoint does."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f'touch {self.marker}',)


@pytest.fixture
def evil(tmp_path):
    marker = tmp_path / 'PWNED'
    path = tmp_path / 'model.pt'
    torch.save({'config': {}, 'state_dict': {}, 'model': Payload(marker), 'payload': Payload(marker)}, path)
    return path, marker


def test_checkpoints_with_code_are_refused_and_never_run(evil, tmp_path):
    from essg_perception.factory import PerceptionConfigError, make_detector, make_predictor
    from essg_perception.gcn_predictor import load_gcn
    from essg_perception.segnet import SegNetError, load_segnet
    from essg_policy.encoder import load_encoder
    from essg_policy.inference import load_inference_encoder, load_inference_policy
    from essg_policy.models import load_policy
    from essg_policy.policies import LearnedPolicy, PolicyError
    path, marker = evil
    with pytest.raises(SegNetError):
        load_segnet(path)
    with pytest.raises(PerceptionConfigError):
        make_detector('segnet', weights=path)
    with pytest.raises(PerceptionConfigError):
        make_predictor('gcn', checkpoint=path)
    with pytest.raises(PolicyError):
        LearnedPolicy.from_checkpoint(path)
    for loader in (load_gcn, load_encoder, load_policy, load_inference_policy, load_inference_encoder):
        with pytest.raises(Exception):  # noqa: B017  whatever the loader raises, it must not unpickle code
            loader(path)
    assert not marker.exists(), 'a loader ran the code of a checkpoint'


def test_data_files_with_pickles_are_refused(tmp_path):
    from essg_perception.detectors import DetectorError
    from essg_perception.segment_detector import SegmentDetector
    from essg_policy.training import load_sequences
    marker = tmp_path / 'PWNED'
    np.save(tmp_path / 'evil.npy', np.array([Payload(marker)], dtype=object), allow_pickle=True)
    import zipfile
    with zipfile.ZipFile(tmp_path / 'evil.npz', 'w') as z:   # an .npz whose arrays are pickled objects
        for name in ('lengths', 'actions', 'format', 'config'):
            z.write(tmp_path / 'evil.npy', f'{name}.npy')
    with pytest.raises(ValueError):
        load_sequences(tmp_path / 'evil.npz')
    with pytest.raises(DetectorError):
        SegmentDetector.load(tmp_path / 'evil.npz')
    assert not marker.exists()
