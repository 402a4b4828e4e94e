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
    use_map: bool = False             # the egocentric map (essg_policy.egomap): ours v2 of issue 15
    factorised: bool = False          # a move head x a rotation head (9 + 3 logits) instead of 27 joint ones
    feature_dim: int = 128            # essg_policy.encoder.FEATURE_DIM
    rgb_hidden: int = 128
    graph_hidden: int = 128
    action_embedding: int = 32
    hidden: int = 256
    map_hidden: int = 128

    @property
    def variant(self) -> str:
        """The variant name of these inputs: lssg_gssg, lssg, gssg, baseline or lstm_act_pose, + _map with the map,
        + _fact with the factorised action head."""
        if self.use_pose:
            name = 'lstm_act_pose'
        else:
            name = {(True, True): 'lssg_gssg', (True, False): 'lssg', (False, True): 'gssg',
                    (False, False): 'baseline'}[(self.use_lssg, self.use_gssg)]
        return name + ('_map' if self.use_map else '') + ('_fact' if self.factorised else '')

    @classmethod
    def for_variant(cls, variant: str, **kw) -> PolicyConfig:
        """The config of a variant name (``kw``: the other fields); raises ValueError for an unknown one.
        ``<variant>_map``: the variant with the egocentric map as well; ``..._fact``: with the factorised head."""
        base, factorised = (variant[:-5], True) if variant.endswith('_fact') else (variant, False)
        base, use_map = (base[:-4], True) if base.endswith('_map') else (base, False)
        flags = {'lssg_gssg': (True, True, False), 'lssg': (True, False, False), 'gssg': (False, True, False),
                 'baseline': (False, False, False), 'lstm_act_pose': (False, False, True)}
        if base not in flags:
            raise ValueError(f'unknown policy variant {variant!r}; one of {sorted(flags)} (each also + _map, '
                             'then + _fact)')
        lssg, gssg, pose = flags[base]
        return cls(use_lssg=lssg, use_gssg=gssg, use_pose=pose, use_map=use_map, factorised=factorised, **kw)
