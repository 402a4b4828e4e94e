"""Which inputs and widths a policy network has: shared by its torch definition (essg_policy.models,
training) and its numpy forward pass (essg_policy.inference, acting)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PolicyConfig:
    """Which inputs the model sees (Table 2's rows; LSTM+Act+Pose is rgb + pose)."""

    use_lssg: bool = True
    use_gssg: bool = True
    use_pose: bool = False
    feature_dim: int = 128            # essg_policy.encoder.FEATURE_DIM
    rgb_hidden: int = 128
    graph_hidden: int = 128
    action_embedding: int = 32
    hidden: int = 256

    @property
    def variant(self) -> str:
        """The variant name of these inputs: lssg_gssg, lssg, gssg, baseline or lstm_act_pose."""
        if self.use_pose:
            return 'lstm_act_pose'
        return {(True, True): 'lssg_gssg', (True, False): 'lssg', (False, True): 'gssg',
                (False, False): 'baseline'}[(self.use_lssg, self.use_gssg)]

    @classmethod
    def for_variant(cls, variant: str, **kw) -> PolicyConfig:
        """The config of a variant name (``kw``: the other fields); raises ValueError for an unknown one."""
        flags = {'lssg_gssg': (True, True, False), 'lssg': (True, False, False), 'gssg': (False, True, False),
                 'baseline': (False, False, False), 'lstm_act_pose': (False, False, True)}
        if variant not in flags:
            raise ValueError(f'unknown policy variant {variant!r}; one of {sorted(flags)}')
        lssg, gssg, pose = flags[variant]
        return cls(use_lssg=lssg, use_gssg=gssg, use_pose=pose, **kw)
