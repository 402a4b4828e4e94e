"""The training pipeline end to end on one small floorplan with tiny budgets: every stage runs, resumes, and
the trained policy and the baselines evaluate through the same cached episodes."""
import json

import pytest

from essg_policy import pipeline as p
from essg_policy.cache import SceneCache
from essg_policy.episode import CachedEpisode, run_episode, traverse
from essg_policy.errors import EssgPolicyError
from essg_policy.evaluation import caption_table, evaluate
from essg_policy.policies import ReplayPolicy, make_policy

SCENE = 'FloorPlan25'   # the smallest iTHOR kitchen (37 reachable cells)


def test_pipeline_stages_resume_and_evaluate(tmp_path):
    paths = p.Paths(tmp_path)
    p.stage_cache([SCENE], paths, width=64, height=64)
    cache = SceneCache.open(paths.cache, SCENE)
    meta = json.loads((paths.cache / SCENE / 'meta.json').read_text())
    assert cache.num_viewpoints == len(meta['viewpoints']) and cache.num_viewpoints % 4 == 0
    assert cache.transitions.shape == (cache.num_viewpoints, 27)
    # the stop action and pure rotations never change the cell
    v = 0
    assert cache.transitions[v, 1] == v and cache.viewpoint(int(cache.transitions[v, 2]))[:2] == cache.viewpoint(v)[:2]
    mtime = (paths.cache / SCENE / 'meta.json').stat().st_mtime
    p.stage_cache([SCENE], paths, width=64, height=64)                      # complete: skipped
    assert (paths.cache / SCENE / 'meta.json').stat().st_mtime == mtime

    p.stage_encoder([SCENE], [SCENE], paths, epochs=1, stride=8, batch=16)
    p.stage_features([SCENE], paths)
    assert cache.features().shape == (cache.num_viewpoints, 128)
    report = p.stage_gcn([SCENE], [SCENE], paths, epochs=1, stride=4)
    assert 0 <= report['gcn']['f1'] <= 1 and report['geometric']['pairs'] == report['gcn']['pairs']
    p.stage_edges([SCENE], paths)
    with pytest.raises(EssgPolicyError, match='essg train demos'):         # none made yet: a clear error
        p.stage_policy('lssg_gssg', [SCENE], [SCENE], paths, il_epochs=1)
    p.stage_demos([SCENE], paths, per_scene=2)
    with pytest.raises(EssgPolicyError, match='no demonstrations of 1 scene'):
        p.load_demos(paths, [SCENE, 'FloorPlan26'])
    demos = p.load_demos(paths, [SCENE])
    assert len(demos) == 2 and all(len(d.actions) <= 40 for d in demos)

    # the expert sees more than a random walk from the same start
    env = CachedEpisode(SceneCache.open(paths.cache, SCENE), predictor='gcn')
    expert = run_episode(env, ReplayPolicy(demos[0].actions), demos[0].start)
    rand = run_episode(env, make_policy('random', paths.models), demos[0].start, seed=3)
    assert expert.metrics.r_node >= rand.metrics.r_node

    # behaviour cloning, one DAgger round (the model's own episodes labelled by the expert), REINFORCE
    target = p.stage_policy('lssg_gssg', [SCENE], [SCENE], paths, il_epochs=2, rl_updates=2, dagger_rounds=1)
    assert target.name == 'policy_lssg_gssg_dagger_rl.pt' and target.is_file()
    assert all((paths.models / f'policy_lssg_gssg_{stage}.pt').is_file() for stage in ('il', 'dagger'))
    rounds = p.dagger_sequences(None, [SCENE], paths, paths.runs / 'policy_lssg_gssg' / 'dagger' / 'round1' /
                                'sequences.npz', starts_per_scene=5, beta=0.5, seed=0)   # written: read back
    assert len(rounds) == 5 and all(1 <= len(s.actions) <= 40 and s.actions.max() < 27 for s in rounds)
    curves = (paths.runs / 'policy_lssg_gssg' / 'il' / 'il_curves.csv').read_text().splitlines()
    assert len(curves) == 3                                                  # header + 2 epochs
    # resume: asking for more epochs continues from the saved state instead of starting over
    from essg_policy.models import PolicyConfig
    from essg_policy.training import TrainConfig, imitation
    seqs = p.demo_sequences([SCENE], paths)
    imitation(seqs, seqs, PolicyConfig(), paths.runs / 'policy_lssg_gssg' / 'il', TrainConfig(epochs=3))
    curves = (paths.runs / 'policy_lssg_gssg' / 'il' / 'il_curves.csv').read_text().splitlines()
    assert [float(line.split(',')[0]) for line in curves[1:]] == [1, 2, 3]

    assert make_policy('lssg_gssg:dagger', paths.models).name == 'lssg_gssg:dagger'

    # the fine-tune with the frontier hand-over in the loop: a network that only turns in place is driven by the
    # explorer after the patience; those steps are recorded with the explorer's action and marked as not its own
    import torch

    from essg_policy.models import PolicyConfig, PolicyNet
    from essg_policy.policies import ActingRules
    from essg_policy.training import rollout
    from essg_sim_bridge.actions import ROTATE_LEFT, STAY, action_index
    spin = action_index(STAY, ROTATE_LEFT)
    turner = PolicyNet(PolicyConfig.for_variant('lssg_gssg_map'))
    with torch.no_grad():
        turner.head[-1].weight.zero_()
        turner.head[-1].bias.zero_()
        turner.head[-1].bias[spin] = 50.0
    seq, rewards = rollout(turner, env, demos[0].start, torch.Generator().manual_seed(0), greedy=True,
                           rules=ActingRules(handover=3))
    assert seq.acted is not None and len(seq.acted) == len(seq.actions) == len(rewards) == 40
    assert seq.acted[:3].all() and not seq.acted.all() and (seq.actions[seq.acted] == spin).all()   # after the patience
    plain, _ = rollout(turner, env, demos[0].start, torch.Generator().manual_seed(0), greedy=True)
    assert plain.acted is None and (plain.actions == spin).all()
    handover = p.stage_policy('lssg_gssg', [SCENE], [SCENE], paths, il_epochs=2, rl_updates=1, dagger_rounds=1,
                              rl_handover=True)
    assert handover.name == 'policy_lssg_gssg_dagger_rl_ho.pt' and handover.is_file()

    # SGGen: DAgger and the fine-tune on a detector's cached graphs (a strict RelCls stands in for the learned
    # detector here: it sees only large objects); cloning is shared, the rounds are kept apart
    from essg_perception.factory import make_detector
    from essg_policy.detector_nodes import write_scene_nodes
    from essg_policy.models import load_policy
    from essg_policy.rollouts import PolicyWeights, policy_episode
    write_scene_nodes(paths.cache, [SCENE], make_detector('relcls', min_pixels=400), predictors=('gcn',))
    with pytest.raises(EssgPolicyError, match='behaviour cloning alone'):
        p.stage_policy('lssg_gssg', [SCENE], [SCENE], paths, il_epochs=2, rl=False, detector='sggen')
    sggen = p.stage_policy('lssg_gssg', [SCENE], [SCENE], paths, il_epochs=2, rl_updates=1, dagger_rounds=1,
                           detector='sggen')
    assert sggen.name == 'policy_lssg_gssg_dagger_sggen_rl.pt' and sggen.is_file()
    assert (paths.runs / 'policy_lssg_gssg' / 'detector_sggen' / 'dagger' / 'round1' / 'sequences.npz').is_file()
    played = policy_episode(PolicyWeights.of(load_policy(sggen)[0]), paths.cache, SCENE, 0, 0, greedy=True,
                            detector='sggen')
    actions = ReplayPolicy(played.sequence.actions)
    on_sggen = run_episode(CachedEpisode(cache, predictor='gcn', detector='sggen'), actions, 0).metrics
    on_relcls = run_episode(CachedEpisode(cache, predictor='gcn'), ReplayPolicy(played.sequence.actions), 0).metrics
    assert played.f1_node == pytest.approx(on_sggen.f1_node) and on_sggen.r_node < on_relcls.r_node

    table, rollouts = evaluate(['random', 'frontier', 'ours_v1'], [SCENE], paths.cache, paths.models, starts=2,
                               captions=True)
    rows = table.summary()
    assert set(rows) == {'random', 'frontier', 'ours_v1', 'traverse'} and rows['ours_v1']['episodes'] == 2
    assert all(r.steps <= 40 for r in rollouts)
    assert all(r.caption for r in rollouts if r.metrics.tp_node)    # the streaming caption of each episode
    captions = caption_table(rollouts, paths.cache).splitlines()
    assert [line.split()[0] for line in captions[2:]] == ['random', 'frontier', 'ours_v1']
    assert rows['traverse']['NoS'] == cache.num_viewpoints
    t = traverse(env)
    assert t.metrics.r_node >= max(r.metrics.r_node for r in rollouts) - 1e-9   # nothing sees more than all

