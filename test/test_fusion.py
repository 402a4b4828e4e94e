"""Global scene graph fusion (paper section 4) on constructed local scene graphs."""
import numpy as np
import pytest

from essg_graph.box_index import BoxIndex, BoxIndexError
from essg_graph.fusion import FusionError, FusionParams, GlobalGraphFusion, Op
from essg_graph.scene_graph import Box3D, DepthView, LocalSceneGraph, ObjectNode, Relation, SceneGraph


def cloud(lo, hi, n=400, seed=0):
    """``n`` points spread uniformly through the box lo..hi (a stand-in for back-projected pixels)."""
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 3))


def lssg(objects, edges=(), viewpoint=(0, 0, 0), step=0, episode=1):
    """A local scene graph; ``objects``: (label, lo, hi) or (label, lo, hi, class_scores[, n])."""
    graph = SceneGraph(scene='Test', episode=episode, step=step)
    points = {}
    for i, spec in enumerate(objects, 1):
        label, lo, hi = spec[:3]
        scores = spec[3] if len(spec) > 3 else {label: 1.0}
        n = spec[4] if len(spec) > 4 else 400
        points[i] = cloud(lo, hi, n, seed=100 * step + i)
        graph.add_node(ObjectNode(i, label, Box3D.from_points(points[i]), class_scores=scores))
    for s, o, predicate, *score in edges:
        graph.add_edge(Relation(s, o, predicate, score[0] if score else 0.9))
    return LocalSceneGraph(graph, points, viewpoint)


def ops(step, edges=False):
    return [(o.op, o.key if edges else o.node_id) for o in (step.edge_ops if edges else step.node_ops)]


def test_two_views_of_one_object_merge():
    fusion = GlobalGraphFusion()
    first = fusion.fuse(lssg([('Sofa', (0, 0, 0), (1.4, 0.9, 0.8))], viewpoint=(0, 0, 0)), step=0)
    assert ops(first) == [(Op.ADD, 1)]
    second = fusion.fuse(lssg([('Sofa', (0.6, 0, 0), (2.0, 0.9, 0.8))], viewpoint=(4, 0, 1), step=1), step=1)
    assert ops(second) == [(Op.UPDATE, 1)] and second.alignment == {1: 1}
    (node,) = fusion.graph.nodes.values()
    assert node.viewpoints == {(0, 0, 0), (4, 0, 1)} and node.observed_steps == [0, 1]
    assert node.class_scores == {'Sofa': 800.0}  # score 1.0 x 400 points, twice
    lo, hi = node.box.min, node.box.max
    assert lo[0] == pytest.approx(0.0, abs=0.08) and hi[0] == pytest.approx(2.0, abs=0.08)
    before = second.node_ops[0].before
    assert before.box.max[0] == pytest.approx(1.4, abs=0.05)  # the op keeps the node as it was


def test_two_nearby_objects_stay_apart():
    fusion = GlobalGraphFusion()
    chairs = [('Chair', (0, 0, 0), (0.5, 0.5, 0.9)), ('Chair', (0.52, 0, 0), (1.02, 0.5, 0.9))]
    fusion.fuse(lssg(chairs, step=0), step=0)
    again = fusion.fuse(lssg(chairs[::-1], viewpoint=(1, 1, 2), step=1), step=1)
    assert len(fusion.graph.nodes) == 2
    # the right-hand chair is local object 1 now: it must go to the node made from it before (2)
    assert again.alignment == {1: 2, 2: 1}
    alone = fusion.fuse(lssg([chairs[0]], viewpoint=(2, 1, 2), step=2), step=2)
    assert alone.alignment == {1: 1} and len(fusion.graph.nodes) == 2


def test_a_wrong_label_is_outvoted_and_replaced():
    fusion = GlobalGraphFusion()
    box = ((0, 0, 0.9), (0.1, 0.1, 1.0))
    fusion.fuse(lssg([('Cup', *box, {'Cup': 0.9, 'Mug': 0.1}, 100)], step=0), step=0)
    assert fusion.graph.nodes[1].label == 'Cup'
    step1 = fusion.fuse(lssg([('Mug', *box, {'Mug': 0.8}, 100)], step=1), step=1)
    # Cup 90 vs Mug 10 + 80 = 90: a tie keeps the current label
    assert ops(step1) == [(Op.UPDATE, 1)] and fusion.graph.nodes[1].label == 'Cup'
    step2 = fusion.fuse(lssg([('Mug', *box, {'Mug': 0.8}, 50)], step=2), step=2)
    assert ops(step2) == [(Op.REPLACE, 1)]
    assert step2.node_ops[0].previous_label == 'Cup'
    node = fusion.graph.nodes[1]
    assert node.label == 'Mug' and node.class_scores == pytest.approx({'Cup': 90.0, 'Mug': 130.0})
    assert node.score == pytest.approx(130 / 220)


def test_vote_weight_is_the_pixel_count_when_given():
    fusion = GlobalGraphFusion()
    local = lssg([('Apple', (0, 0, 0), (0.1, 0.1, 0.1), {'Apple': 0.5}, 40)])
    local.graph.nodes[1].num_points = 1000  # perception sent 40 of its 1000 pixels
    fusion.fuse(local, step=0)
    assert fusion.graph.nodes[1].class_scores == {'Apple': 500.0}


def test_an_edge_is_added_updated_and_replaced():
    fusion = GlobalGraphFusion()
    objects = [('Apple', (0.4, 0.4, 0.75), (0.5, 0.5, 0.85)), ('DiningTable', (0, 0, 0), (1.2, 0.9, 0.75))]
    s0 = fusion.fuse(lssg(objects, [(1, 2, 'on', 0.6)], step=0), step=0)
    assert ops(s0, edges=True) == [(Op.ADD, (1, 2))]
    s1 = fusion.fuse(lssg(objects, [(1, 2, 'on', 0.6)], viewpoint=(1, 0, 0), step=1), step=1)
    assert ops(s1, edges=True) == [(Op.UPDATE, (1, 2))]
    assert fusion.predicate_scores(1, 2) == pytest.approx({'on': 1.2})
    s2 = fusion.fuse(lssg(objects, [(1, 2, 'next_to', 0.9)], viewpoint=(2, 0, 0), step=2), step=2)
    assert ops(s2, edges=True) == [(Op.UPDATE, (1, 2))] and fusion.graph.edges[(1, 2)].predicate == 'on'
    s3 = fusion.fuse(lssg(objects, [(1, 2, 'next_to', 0.5)], viewpoint=(3, 0, 0), step=3), step=3)
    assert ops(s3, edges=True) == [(Op.REPLACE, (1, 2))] and s3.edge_ops[0].previous_predicate == 'on'
    rel = fusion.graph.edges[(1, 2)]
    assert rel.predicate == 'next_to' and rel.score == pytest.approx(1.4 / 2.6)


def test_edges_map_through_the_alignment_not_local_ids():
    fusion = GlobalGraphFusion()
    apple, table = ('Apple', (0.4, 0.4, 0.75), (0.5, 0.5, 0.85)), ('DiningTable', (0, 0, 0), (1.2, 0.9, 0.75))
    fusion.fuse(lssg([apple, table], step=0), step=0)
    step = fusion.fuse(lssg([table, apple], [(2, 1, 'on')], step=1), step=1)  # local ids swapped
    assert ops(step, edges=True) == [(Op.ADD, (1, 2))] and fusion.graph.edges[(1, 2)].predicate == 'on'


def test_alignment_is_one_to_one_best_object_wins():
    fusion = GlobalGraphFusion()
    fusion.fuse(lssg([('Bed', (0, 0, 0), (2, 1.6, 0.6))], step=0), step=0)
    # two local objects inside the bed's box: the one filling it better takes the node
    step = fusion.fuse(lssg([('Bed', (0, 0, 0), (0.5, 0.5, 0.6)), ('Bed', (0.1, 0.1, 0), (2, 1.6, 0.6))],
                            step=1), step=1)
    assert step.alignment[2] == 1 and step.alignment[1] != 1
    assert ops(step) == [(Op.UPDATE, 1), (Op.ADD, 2)]


@pytest.mark.parametrize('mode,aligned', [('symmetric', False), ('paper', True)])
def test_a_small_object_inside_a_large_node(mode, aligned):
    """Symmetric alignment keeps a book from merging with the shelf that contains it."""
    fusion = GlobalGraphFusion(FusionParams(alignment=mode))
    fusion.fuse(lssg([('Shelf', (0, 0, 0), (1, 0.4, 1.8))], step=0), step=0)
    step = fusion.fuse(lssg([('Book', (0.2, 0.1, 0.5), (0.25, 0.3, 0.75), {'Book': 1.0}, 200)], step=1), step=1)
    assert (step.alignment[1] == 1) == aligned
    assert len(fusion.graph.nodes) == (1 if aligned else 2)


def test_a_partial_node_inside_a_full_view_aligns_in_symmetric_mode():
    fusion = GlobalGraphFusion()
    fusion.fuse(lssg([('Sofa', (0, 0, 0), (0.5, 0.9, 0.8))], step=0), step=0)   # a quarter of the sofa
    step = fusion.fuse(lssg([('Sofa', (0, 0, 0), (2.0, 0.9, 0.8))], step=1), step=1)
    assert step.alignment == {1: 1} and len(fusion.graph.nodes) == 1


def test_duplicate_nodes_merge_when_one_contains_the_other_and_edges_move():
    fusion = GlobalGraphFusion()
    fusion.fuse(lssg([('CounterTop', (0, 0, 0), (0.5, 0.6, 0.9))], step=0), step=0)
    s1 = fusion.fuse(lssg([('CounterTop', (2.5, 0, 0), (3.0, 0.6, 0.9)), ('Kettle', (2.6, 0.1, 0.9), (2.8, 0.3, 1.1))],
                          [(2, 1, 'on')], step=1), step=1)
    assert s1.alignment == {1: 2, 2: 3} and (3, 2) in fusion.graph.edges
    # the whole counter: aligned with one end, it then contains the other end, which is absorbed
    s2 = fusion.fuse(lssg([('CounterTop', (0, 0, 0), (3.0, 0.6, 0.9), {'CounterTop': 1.0}, 1500)], step=2), step=2)
    assert sorted(fusion.graph.nodes) == [1, 3]
    assert (Op.REMOVE, 2) in ops(s2) and (Op.UPDATE, 1) in ops(s2)
    assert ops(s2, edges=True) == [(Op.ADD, (3, 1)), (Op.REMOVE, (3, 2))]
    assert fusion.graph.edges[(3, 1)].predicate == 'on'
    assert fusion.graph.nodes[1].observed_steps == [0, 1, 2] and s2.alignment == {1: 1}


def test_nodes_seen_in_one_frame_never_merge_without_merge_co_observed():
    fusion = GlobalGraphFusion(FusionParams(merge_co_observed=0.0))
    # two pillows, one lying inside the other's box, both detected in one frame
    step = fusion.fuse(lssg([('Pillow', (0, 0, 0.5), (0.6, 0.4, 0.7)), ('Pillow', (0.1, 0.1, 0.55), (0.3, 0.3, 0.65))]),
                       step=0)
    assert len(fusion.graph.nodes) == 2 and ops(step) == [(Op.ADD, 1), (Op.ADD, 2)]


def test_fragments_seen_in_one_frame_merge_when_merge_co_observed_allows():
    # a learned detector splits one counter into a large and a small fragment of the same label
    frame = [('CounterTop', (0, 0, 0.8), (2.0, 0.6, 0.9)),
             ('CounterTop', (1.5, 0.1, 0.82), (1.9, 0.5, 0.88), {'CounterTop': 1.0}, 100)]
    apart = GlobalGraphFusion(FusionParams(merge_co_observed=0.0))
    apart.fuse(lssg(frame), step=0)
    merged = GlobalGraphFusion(FusionParams(merge_co_observed=0.9))
    step = merged.fuse(lssg(frame), step=0)
    assert len(apart.graph.nodes) == 2 and list(merged.graph.nodes) == [1]
    assert (Op.ADD, 1) in ops(step) and merged.graph.nodes[1].num_points >= apart.graph.nodes[1].num_points
    # a fragment that only half lies inside stays a node of its own
    half = [frame[0], ('CounterTop', (1.8, 0.1, 0.82), (2.2, 0.5, 0.88), {'CounterTop': 1.0}, 100)]
    other = GlobalGraphFusion(FusionParams(merge_co_observed=0.9))
    other.fuse(lssg(half), step=0)
    assert len(other.graph.nodes) == 2


def test_fragments_of_two_labels_merge_when_their_class_scores_overlap_enough():
    # a cabinet split into a door the detector half believes is a drawer, and a bowl in the cabinet
    cabinet = ('Cabinet', (0, 0, 0), (0.6, 0.5, 0.8), {'Cabinet': 0.7, 'Drawer': 0.3})
    door = ('Drawer', (0.05, 0.0, 0.1), (0.3, 0.1, 0.7), {'Drawer': 0.55, 'Cabinet': 0.45}, 150)
    bowl = ('Bowl', (0.2, 0.2, 0.3), (0.4, 0.4, 0.4), {'Bowl': 0.9, 'Cup': 0.1}, 150)
    same_label_only = GlobalGraphFusion(FusionParams(merge_label_overlap=0.0))
    same_label_only.fuse(lssg([cabinet, door, bowl]), step=0)
    assert sorted(n.label for n in same_label_only.graph.nodes.values()) == ['Bowl', 'Cabinet', 'Drawer']
    overlap = GlobalGraphFusion(FusionParams(merge_label_overlap=0.3))   # cabinet / door overlap 0.75
    overlap.fuse(lssg([cabinet, door, bowl]), step=0)
    assert sorted(n.label for n in overlap.graph.nodes.values()) == ['Bowl', 'Cabinet']   # the bowl stays
    strict = GlobalGraphFusion(FusionParams(merge_label_overlap=0.8))
    strict.fuse(lssg([cabinet, door, bowl]), step=0)
    assert len(strict.graph.nodes) == 3


def test_a_node_whose_label_stays_uncertain_is_withheld_with_label_confirm():
    unsure = ('Cabinet', (0, 0, 0), (0.6, 0.5, 0.8), {'Cabinet': 0.4, 'Drawer': 0.35, 'Shelf': 0.25})
    sure = ('Bowl', (2, 0, 0.3), (2.2, 0.2, 0.4), {'Bowl': 0.9, 'Cup': 0.1})
    fusion = GlobalGraphFusion(FusionParams(label_confirm=0.5))
    step = fusion.fuse(lssg([unsure, sure]), step=0)
    assert [n.label for n in fusion.graph.nodes.values()] == ['Bowl'] and ops(step) == [(Op.ADD, 2)]
    # the next view agrees that it is a cabinet: published once the label's share reaches 0.5
    later = fusion.fuse(lssg([('Cabinet', (0, 0, 0), (0.6, 0.5, 0.8), {'Cabinet': 0.9, 'Drawer': 0.1})], step=1),
                        step=1)
    assert sorted(fusion.graph.nodes) == [1, 2] and ops(later) == [(Op.ADD, 1)]
    assert fusion.graph.nodes[1].score >= 0.5
    assert GlobalGraphFusion().fuse(lssg([unsure]), step=0).node_ops   # 0 (the default): published at once


def test_the_node_verifier_withholds_nodes_it_doubts_and_publishes_them_once_it_trusts_them(tmp_path):
    from essg_graph.fusion import FusionConfigError
    from essg_graph.node_verifier import FEATURES, NodeVerifier
    # a verifier that trusts Sofas and doubts Drawers, and trusts any node seen in two frames or more
    n = len(FEATURES)
    weights = np.zeros(n)
    weights[FEATURES.index('label_prior')] = 2.0
    weights[FEATURES.index('log_observations')] = 6.0      # log(1 + 1) x 6 = 4.2, log(1 + 2) x 6 = 6.6
    flat = np.array([[0.0] * 4, [1.0] * 4])                 # no label geometry: misfits are constant
    verifier = NodeVerifier(np.zeros(n), np.ones(n), weights, 0.5, {'Sofa': 3.0, 'Drawer': -3.0}, 0.0,
                            {'Sofa': flat}, flat, 'test')
    path = verifier.save(tmp_path / 'v.npz')
    assert NodeVerifier.load(path).label_prior == verifier.label_prior
    sofa, drawer = ('Sofa', (0, 0, 0), (1.4, 0.9, 0.8)), ('Drawer', (3, 0, 0.2), (3.5, 0.4, 0.5))
    fusion = GlobalGraphFusion(FusionParams(node_verifier=str(path), verifier_threshold=0.25))
    first = fusion.fuse(lssg([sofa, drawer]), step=0)
    assert ops(first) == [(Op.ADD, 1)] and sorted(fusion.candidates.nodes) == [1, 2]
    later = fusion.fuse(lssg([sofa, drawer], viewpoint=(1, 0, 0), step=1), step=1)
    assert (Op.ADD, 2) in ops(later) and sorted(fusion.graph.nodes) == [1, 2]   # seen twice: trusted
    assert ops(GlobalGraphFusion(FusionParams(node_verifier=str(path), verifier_threshold=0.0)).fuse(
        lssg([sofa, drawer]), step=0)) == [(Op.ADD, 1), (Op.ADD, 2)]
    assert ops(GlobalGraphFusion().fuse(lssg([sofa, drawer]), step=0)) == [(Op.ADD, 1), (Op.ADD, 2)]
    (tmp_path / 'bad.npz').write_bytes(b'not a verifier')
    for bad in (tmp_path / 'bad.npz', tmp_path / 'missing.npz', 'nonexistent_name'):
        with pytest.raises(FusionConfigError, match='node_verifier'):
            GlobalGraphFusion(FusionParams(node_verifier=str(bad)))


def test_the_verifier_sees_how_long_the_graph_has_been_mapping(tmp_path):
    from essg_graph.node_verifier import FEATURES, MAX_FRAMES, NodeVerifier
    # a verifier that doubts whatever first appears late in a long run (false nodes pile up as views accumulate)
    n = len(FEATURES)
    weights = np.zeros(n)
    weights[FEATURES.index('log_frames')] = -6.0              # bias 8: log(1 + 1) x 6 = 4.2, log(1 + 22) x 6 = 18.8
    flat = np.array([[0.0] * 4, [1.0] * 4])
    path = NodeVerifier(np.zeros(n), np.ones(n), weights, 8.0, {}, 0.0, {}, flat, 'test').save(tmp_path / 'v.npz')
    fusion = GlobalGraphFusion(FusionParams(node_verifier=str(path), verifier_threshold=0.25))
    sofa, chair = ('Sofa', (0, 0, 0), (1.4, 0.9, 0.8)), ('Chair', (3, 0, 0), (3.5, 0.5, 0.9))
    assert ops(fusion.fuse(lssg([sofa]), step=0)) == [(Op.ADD, 1)]
    assert fusion.verifier_features([1])[0, FEATURES.index('log_frames')] == pytest.approx(np.log(2))
    for step in range(1, 21):
        fusion.fuse(lssg([], step=step), step=step)
    late = fusion.fuse(lssg([chair], step=21), step=21)
    assert ops(late) == [] and sorted(fusion.candidates.nodes) == [1, 2] and list(fusion.graph.nodes) == [1]
    assert fusion.verifier_features([2])[0, FEATURES.index('log_frames')] == pytest.approx(np.log(23))
    fusion.steps_fused = 10 * MAX_FRAMES                     # held beyond the longest runs it was fitted on
    assert fusion.verifier_features([2])[0, FEATURES.index('log_frames')] == pytest.approx(np.log1p(MAX_FRAMES))


def test_a_fitted_verifier_separates_real_from_false_nodes():
    from essg_graph.node_verifier import FEATURES, fit_verifier
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3000, len(FEATURES) - 3))
    labels = ['Cabinet', 'Drawer', 'Chair'] * 1000
    real = x[:, 0] + 0.5 * x[:, 1] - np.array([lab == 'Drawer' for lab in labels]) + 0.5 * rng.normal(size=3000) > 0
    model = fit_verifier(x, labels, real)
    p = model.probabilities(x, labels)
    assert ((p >= 0.5) == real).mean() > 0.85
    assert model.label_prior['Drawer'] < model.label_prior['Cabinet']
    assert model.weights[FEATURES.index('evidence')] > 1.0


def test_objects_with_too_few_points_are_skipped_with_their_edges():
    fusion = GlobalGraphFusion(FusionParams(min_points_new_node=10))
    local = lssg([('Pen', (0, 0, 0.8), (0.1, 0.01, 0.81), {'Pen': 1.0}, 5), ('Desk', (0, 0, 0), (1, 0.6, 0.8))],
                 [(1, 2, 'on')])
    local.points[3] = np.zeros((0, 3))
    local.graph.add_node(ObjectNode(3, 'Book', Box3D((0, 0, 0), (0.1, 0.1, 0.1))))
    step = fusion.fuse(local, step=0)
    assert set(step.skipped) == {1, 3} and 'no points' in step.skipped[3]
    assert list(fusion.graph.nodes) == [1] and not fusion.graph.edges


def test_point_store_is_bounded_and_box_robust():
    fusion = GlobalGraphFusion(FusionParams(max_points_per_node=300, max_points_per_object=0))
    for step in range(4):
        local = lssg([('Bed', (0, 0, 0), (2, 1.6, 0.6), {'Bed': 1.0}, 3000)], step=step, viewpoint=(step, 0, 0))
        local.points[1] = np.vstack([local.points[1], [[5.0, 5.0, 5.0]]])  # one flying pixel
        fusion.fuse(local, step=step)
    node = fusion.graph.nodes[1]
    assert node.num_points <= 300 and len(fusion.node_points(1)) == node.num_points
    assert node.box.max[0] < 2.1  # the outlier does not stretch the box


def test_fusion_is_deterministic():
    def run():
        fusion = GlobalGraphFusion()
        objects = [('Apple', (0.4, 0.4, 0.75), (0.5, 0.5, 0.85)), ('DiningTable', (0, 0, 0), (1.2, 0.9, 0.75)),
                   ('Chair', (1.3, 0, 0), (1.8, 0.5, 0.9))]
        for step in range(3):
            fusion.fuse(lssg(objects[step % 2:], [(1, 2, 'on')], viewpoint=(step, 0, 0), step=step), step=step)
        return fusion.graph.to_node_link()
    assert run() == run()


def test_bad_local_graphs_are_rejected_without_changes():
    fusion = GlobalGraphFusion()
    fusion.fuse(lssg([('Sofa', (0, 0, 0), (2, 0.9, 0.8))]), step=0)
    before = fusion.graph.to_node_link()
    nan_score = lssg([('Sofa', (0, 0, 0), (2, 0.9, 0.8), {'Sofa': float('nan')})], step=1)
    with pytest.raises(FusionError, match='not finite'):   # (an unknown label costs its node only: test/faults)
        fusion.fuse(nan_score, step=1)
    nan_points = lssg([('Sofa', (0, 0, 0), (2, 0.9, 0.8))], step=1)
    nan_points.points[1][3] = np.nan
    with pytest.raises(FusionError, match='NaN'):
        fusion.fuse(nan_points, step=1)
    stray = lssg([('Sofa', (0, 0, 0), (2, 0.9, 0.8))], step=1)
    stray.points[7] = np.zeros((3, 3))
    with pytest.raises(FusionError, match=r'\[7\]'):
        fusion.fuse(stray, step=1)
    bad_predicate = lssg([('Sofa', (0, 0, 0), (2, 0.9, 0.8)), ('Pillow', (0, 0, 0.8), (0.4, 0.3, 1))],
                         [(2, 1, 'levitates')], step=1)
    with pytest.raises(FusionError, match='levitates'):
        fusion.fuse(bad_predicate, step=1)
    for score in (float('nan'), float('inf'), -0.5):   # one bad edge score among good ones names its edge
        bad_score = lssg([('Sofa', (0, 0, 0), (2, 0.9, 0.8)), ('Pillow', (0, 0, 0.8), (0.4, 0.3, 1)),
                          ('Book', (1, 0, 0.8), (1.2, 0.3, 0.9))], [(2, 1, 'on'), (3, 1, 'on'), (2, 3, 'next_to')],
                         step=1)
        bad_score.graph.edges[(3, 1)] = Relation(3, 1, 'on', score)
        with pytest.raises(FusionError, match=r'edge 3->1: score .* is not finite and >= 0'):
            fusion.fuse(bad_score, step=1)
    assert fusion.graph.to_node_link() == before


@pytest.mark.parametrize('bad', [{'alignment_threshold': 0.0}, {'alignment': 'magic'}, {'voxel_size': -1.0},
                                 {'edge_vote': 'sum'}, {'box_percentile': 60.0}])
def test_bad_parameters_are_named(bad):
    with pytest.raises(FusionError, match=next(iter(bad))):
        FusionParams(**bad)


def test_reset_starts_ids_again():
    fusion = GlobalGraphFusion()
    fusion.fuse(lssg([('Sofa', (0, 0, 0), (2, 0.9, 0.8))]), step=0)
    fusion.reset(scene='Other', episode=5)
    assert not fusion.graph.nodes and fusion.graph.episode == 5
    step = fusion.fuse(lssg([('Bed', (5, 5, 0), (7, 6.6, 0.6))], episode=5), step=0)
    assert ops(step) == [(Op.ADD, 1)]


def test_box_index_matches_brute_force():
    rng = np.random.default_rng(3)
    index = BoxIndex(cell=0.7)
    boxes = {}
    for key in range(200):
        lo = rng.uniform(-5, 5, 3)
        boxes[key] = (lo, lo + rng.uniform(0.01, 2.5, 3))
        index.insert(key, *boxes[key])
    for key in range(0, 200, 3):  # move a third, remove a few
        lo = rng.uniform(-5, 5, 3)
        boxes[key] = (lo, lo + rng.uniform(0.01, 1.0, 3))
        index.insert(key, *boxes[key])
    for key in range(1, 200, 17):
        index.remove(key)
        del boxes[key]
    for _ in range(100):
        lo = rng.uniform(-6, 6, 3)
        hi = lo + rng.uniform(0, 3, 3)
        expect = sorted(k for k, (a, b) in boxes.items() if np.all(a <= hi) and np.all(b >= lo))
        assert index.query(lo, hi) == expect
    assert len(index) == len(boxes)
    with pytest.raises(BoxIndexError):
        index.insert(1, (0, 0, 0), (-1, 0, 0))


@pytest.mark.parametrize('brute_force_pairs', [60_000, 0])   # the pairs tested at once, and the walk of cells
def test_box_index_batch_calls_match_single_ones(monkeypatch, brute_force_pairs):
    """insert_many (moves within and across cells, new keys, an oversize box) and query_many give what insert
    and query give one by one; a bad box in a batch is refused."""
    import essg_graph.box_index as box_index
    monkeypatch.setattr(box_index, '_BRUTE_FORCE_PAIRS', brute_force_pairs)
    rng = np.random.default_rng(5)
    batched, single = BoxIndex(cell=0.5), BoxIndex(cell=0.5)
    for round_ in range(6):
        keys = sorted({int(k) for k in rng.integers(0, 120, 40)})
        lo = rng.uniform(-4, 4, (len(keys), 3))
        hi = lo + rng.uniform(0.0, 0.6 if round_ % 2 else 0.02, (len(keys), 3))  # odd rounds: most change cells
        if round_ == 3:
            hi[0] = lo[0] + (5000.0, 1.0, 1.0)   # more cells than _MAX_CELLS_PER_BOX: the oversize list
        batched.insert_many(keys, lo, hi)
        for key, a, b in zip(keys, lo, hi):
            single.insert(key, a, b)
        for key in keys[::9]:
            batched.remove(key)
            single.remove(key)
        q_lo = rng.uniform(-5, 5, (15, 3))
        q_hi = q_lo + rng.uniform(0, 2, (15, 3))
        query, found, found_lo, found_hi = batched.query_many(q_lo, q_hi)
        for q in range(15):
            mine = found[query == q].tolist()
            assert mine == single.query(q_lo[q], q_hi[q])
            corners = zip(found_lo[query == q].tolist(), found_hi[query == q].tolist())
            assert [batched.box(k) for k in mine] == [(tuple(a), tuple(b)) for a, b in corners]
    assert len(batched) == len(single)
    with pytest.raises(BoxIndexError, match='box 7'):
        batched.insert_many([6, 7], np.zeros((2, 3)), np.array([[1.0, 1, 1], [np.nan, 1, 1]]))


# existence belief ------------------------------------------------------------------------------------
def camera_view(depth_m: float, binning: int = 6):
    """A 300 x 300 camera at the origin looking along +x (optical z), every pixel seeing a surface at depth_m."""
    K = np.array([[150.0, 0.0, 149.5], [0.0, 150.0, 149.5], [0.0, 0.0, 1.0]])
    rotation = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])   # optical -> map
    return DepthView.from_depth(np.full((300, 300), depth_m, np.float32), K, rotation, np.zeros(3), binning)


def detection(label, lo, hi, score, step, view=None):
    local = lssg([(label, lo, hi, {label: score})], step=step)
    local.graph.nodes[1].score = score
    local.view = view
    return local


def test_a_weak_detection_is_published_only_once_it_is_confirmed():
    fusion = GlobalGraphFusion()
    first = fusion.fuse(detection('Chair', (2, -0.3, -0.3), (2.5, 0.3, 0.3), 0.5, 0), step=0)
    assert not first.node_ops and not fusion.graph.nodes and len(fusion.candidates.nodes) == 1
    assert fusion.existence(1) == pytest.approx(0.5)
    second = fusion.fuse(detection('Chair', (2, -0.3, -0.3), (2.5, 0.3, 0.3), 0.6, 1), step=1)
    assert ops(second) == [(Op.ADD, 1)] and set(fusion.graph.nodes) == {1}


def test_a_node_missed_in_view_is_removed_and_an_occluded_one_is_not():
    for depth, removed in ((5.0, True), (1.0, False)):   # a wall behind the chair, or a surface in front of it
        fusion = GlobalGraphFusion()
        fusion.fuse(detection('Chair', (2, -0.3, -0.3), (2.5, 0.3, 0.3), 1.0, 0), step=0)
        assert set(fusion.graph.nodes) == {1}
        steps = [fusion.fuse(lssg([], step=t), step=t) for t in range(1, 3)]
        for t in range(3, 8):
            empty = lssg([], step=t)
            empty.view = camera_view(depth)
            steps.append(fusion.fuse(empty, step=t))
        removes = [(s.step, o.node_id) for s in steps for o in s.node_ops if o.op == Op.REMOVE]
        if removed:   # 1.0 of evidence, 0.5 per miss: gone at the 4th miss (-1.0)
            assert removes == [(6, 1)] and not fusion.graph.nodes and not fusion.candidates.nodes
        else:
            assert not removes and set(fusion.graph.nodes) == {1} and fusion.existence(1) == 1.0


def test_nodes_outside_the_view_or_too_small_are_not_missed():
    fusion = GlobalGraphFusion()
    behind = ('Sofa', (-3, -1, -0.5), (-2, 1, 0.5))
    tiny = ('Cup', (4.0, 0.0, 0.0), (4.06, 0.06, 0.06), {'Cup': 1.0}, 60)
    fusion.fuse(lssg([behind, tiny]), step=0)   # behind the camera, and 6 cm at 4 m (~4 pixels)
    for t in range(1, 6):
        empty = lssg([], step=t)
        empty.view = camera_view(5.0)
        fusion.fuse(empty, step=t)
    assert set(fusion.graph.nodes) == {1, 2} and fusion.existence(1) == fusion.existence(2) == 1.0


def test_a_detection_in_front_hides_a_node_within_the_depth_tolerance():
    """A pan 10 cm in front of a burner: the view's depth there is within visibility_tolerance of the
    burner, so only the pan's own detection says the burner is hidden (RelCls lost burners this way)."""
    burner = ('StoveBurner', (3.0, -0.15, -0.15), (3.01, 0.15, 0.15))     # 15 x 15 px at 3 m
    pan = ('Pan', (2.9, -0.2, -0.2), (2.905, 0.2, 0.2))
    for with_pan, removed in ((True, False), (False, True)):
        fusion = GlobalGraphFusion()
        fusion.fuse(lssg([burner]), step=0)
        for t in range(1, 6):
            local = lssg([pan] if with_pan else [], step=t)
            local.view = camera_view(2.9 if with_pan else 3.0)
            fusion.fuse(local, step=t)
        labels = {n.label for n in fusion.candidates.nodes.values()}
        assert ('StoveBurner' not in labels) == removed, (with_pan, labels)


def test_a_small_node_is_measured_in_full_resolution_pixels():
    """12 cm at 3 m is 6 x 6 = 36 px, below visibility_min_pixels (100), though it touches 2 x 2 binned
    cells (144 px at binning 6): not missed."""
    fusion = GlobalGraphFusion()
    fusion.fuse(lssg([('Apple', (3.0, -0.06, -0.06), (3.01, 0.06, 0.06))]), step=0)
    for t in range(1, 6):
        empty = lssg([], step=t)
        empty.view = camera_view(3.0)
        fusion.fuse(empty, step=t)
    assert fusion.existence(1) == 1.0


def test_edges_appear_with_their_confirmed_ends():
    fusion = GlobalGraphFusion()
    objs = [('DiningTable', (2, -1, -0.8), (3, 1, 0)), ('Cup', (2.4, 0, 0), (2.6, 0.2, 0.2))]
    weak = lssg([(lbl, lo, hi, {lbl: 0.6}) for lbl, lo, hi in objs], [(2, 1, 'on', 0.9)], step=0)
    for n in weak.graph.nodes.values():
        n.score = 0.6
    first = fusion.fuse(weak, step=0)
    assert not first.edge_ops and not fusion.graph.edges
    again = lssg([(lbl, lo, hi, {lbl: 0.6}) for lbl, lo, hi in objs], [(2, 1, 'on', 0.9)], step=1)
    for n in again.graph.nodes.values():
        n.score = 0.6
    second = fusion.fuse(again, step=1)
    assert sorted(ops(second)) == [(Op.ADD, 1), (Op.ADD, 2)] and ops(second, edges=True) == [(Op.ADD, (2, 1))]
    assert fusion.graph.edges[(2, 1)].predicate == 'on'
