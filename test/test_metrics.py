"""Metrics against hand-computed cases: node/edge matching, P/R/F1, Sim (eq. 2), Div (eq. 3), p_t (eq. 4)."""
import pytest

from essg_graph.metrics import (
    LAMBDA_D,
    LAMBDA_NODE,
    LAMBDA_P,
    RHO,
    EpisodeResult,
    GraphMetrics,
    GroundTruthIndex,
    MatchRule,
    MetricsError,
    ResultsTable,
    average,
    diversity,
    evaluate,
    reward,
    score,
    similarity,
)
from essg_graph.scene_graph import Box3D, ObjectNode, Relation, SceneGraph


def graph(nodes, edges=()):
    g = SceneGraph()
    for node_id, label, center, size, *vps in nodes:
        g.add_node(ObjectNode(node_id, label, Box3D(center, size), viewpoints=set(vps[0]) if vps else set(),
                              object_id=f'{label}|{node_id}'))
    for s, o, p in edges:
        g.add_edge(Relation(s, o, p))
    return g


GT = graph([(1, 'DiningTable', (0, 0, 0.4), (1.2, 0.8, 0.8)),
            (2, 'Chair', (0, 0.7, 0.45), (0.5, 0.5, 0.9)),
            (3, 'Chair', (0, -0.7, 0.45), (0.5, 0.5, 0.9)),
            (4, 'Apple', (0.2, 0, 0.85), (0.1, 0.1, 0.1))],
           [(4, 1, 'on'), (2, 1, 'next_to'), (3, 1, 'next_to'), (2, 3, 'close_by')])


def test_hand_computed_precision_recall_f1():
    pred = graph([(10, 'DiningTable', (0.3, 0, 0.4), (0.6, 0.8, 0.8)),   # a partial view: centre inside
                  (11, 'Chair', (0.05, 0.75, 0.45), (0.4, 0.4, 0.8)),   # chair 2
                  (12, 'Chair', (3.0, 3.0, 0.45), (0.4, 0.4, 0.8)),     # nowhere near a chair
                  (13, 'Tomato', (0.2, 0, 0.85), (0.1, 0.1, 0.1)),      # the apple, wrong label
                  (14, 'Sofa', (2, 0, 0.4), (2, 0.9, 0.8))],
                 [(11, 10, 'next_to'),      # correct
                  (13, 10, 'on'),           # subject not matched
                  (10, 11, 'bigger_than'),  # not in the ground truth
                  (12, 10, 'next_to')])     # subject not matched
    m = evaluate(pred, GT)
    assert (m.tp_node, m.n_pred_node, m.n_gt_node) == (2, 5, 4)
    assert m.p_node == pytest.approx(0.4) and m.r_node == pytest.approx(0.5)
    assert m.f1_node == pytest.approx(2 * 0.4 * 0.5 / 0.9)
    assert (m.tp_edge, m.n_pred_edge, m.n_gt_edge) == (1, 4, 4)
    assert m.p_edge == pytest.approx(0.25) and m.r_edge == pytest.approx(0.25) and m.f1_edge == pytest.approx(0.25)
    assert m.node_matches == {10: 1, 11: 2}


def test_edge_direction_and_predicate_must_agree():
    nodes = [(1, 'DiningTable', (0, 0, 0.4), (1.2, 0.8, 0.8)), (4, 'Apple', (0.2, 0, 0.85), (0.1, 0.1, 0.1))]
    assert evaluate(graph(nodes, [(4, 1, 'on')]), GT).tp_edge == 1
    assert evaluate(graph(nodes, [(1, 4, 'on')]), GT).tp_edge == 0
    assert evaluate(graph(nodes, [(4, 1, 'in')]), GT).tp_edge == 0
    assert evaluate(graph(nodes, [(4, 1, 'not_a_predicate')]), GT).tp_edge == 0


def test_matching_is_one_to_one_closest_first():
    # two predicted chairs near chair 2: only the closer one matches; the other finds chair 3 too far
    pred = graph([(1, 'Chair', (0.2, 0.7, 0.45), (0.3, 0.3, 0.3)), (2, 'Chair', (0.0, 0.72, 0.45), (0.3, 0.3, 0.3))])
    assert GroundTruthIndex(GT).match_nodes(pred) == {2: 2}
    # two predictions between two chairs: greedy takes the globally closest pair first
    pred = graph([(1, 'Chair', (0, 0.2, 0.45), (0.3, 0.3, 0.3)), (2, 'Chair', (0, 0.5, 0.45), (0.3, 0.3, 0.3))])
    rule = MatchRule(margin=0.5)
    assert GroundTruthIndex(GT, rule).match_nodes(pred) == {2: 2}  # 1 is 0.9 from chair 3 > 0.25 + 0.5
    rule = MatchRule(margin=0.7)
    assert GroundTruthIndex(GT, rule).match_nodes(pred) == {2: 2, 1: 3}


def test_partially_observed_objects_match_under_both_rules_and_oversized_boxes_differ():
    half_table = graph([(1, 'DiningTable', (-0.3, 0, 0.4), (0.6, 0.8, 0.8))])
    for rule in (MatchRule('center'), MatchRule('overlap')):
        assert evaluate(half_table, GT, rule).tp_node == 1
    huge = graph([(1, 'DiningTable', (0, 0, 0.4), (3.6, 2.4, 2.4))])  # 27x the table's volume
    assert evaluate(huge, GT, MatchRule('center')).tp_node == 1
    assert evaluate(huge, GT, MatchRule('overlap')).tp_node == 0
    flat = graph([(1, 'DiningTable', (0, 0, 0.79), (1.0, 0.6, 0.0))])  # only the top was seen
    assert evaluate(flat, GT, MatchRule('overlap')).tp_node == 1


def test_center_margin():
    near = graph([(1, 'Apple', (0.2, 0, 0.98), (0.05, 0.05, 0.05))])  # centre 0.08 above the apple's top
    assert evaluate(near, GT, MatchRule(margin=0.1)).tp_node == 1
    assert evaluate(near, GT, MatchRule(margin=0.05)).tp_node == 0


def test_empty_graphs_score_zero():
    m = evaluate(SceneGraph(), GT)
    assert (m.p_node, m.r_node, m.f1_node, m.p_edge, m.r_edge, m.f1_edge) == (0, 0, 0, 0, 0, 0)
    m = evaluate(GT, SceneGraph())
    assert m.p_node == 0 and m.n_pred_node == 4 and m.n_gt_node == 0


def test_ground_truth_against_itself_is_perfect_and_index_is_reusable():
    index = GroundTruthIndex(GT)
    for _ in range(2):
        m = index.evaluate(GT)
        assert (m.p_node, m.r_node, m.p_edge, m.r_edge, m.f1_edge) == (1, 1, 1, 1, 1)
    assert index.evaluate(SceneGraph()).r_node == 0


def test_similarity_diversity_and_score():
    m = GraphMetrics(p_node=0.4, r_node=0.5, f1_node=0.0, p_edge=1 / 3, r_edge=0.25, f1_edge=0.0,
                     tp_node=0, n_pred_node=0, n_gt_node=0, tp_edge=0, n_pred_edge=0, n_gt_edge=0)
    assert (LAMBDA_NODE, LAMBDA_P, LAMBDA_D, RHO) == (0.1, 0.5, 0.001, 0.001)
    sim = 0.1 * (0.5 + 0.5 * 0.4) + 0.25 + 0.5 / 3
    assert similarity(m) == pytest.approx(sim)
    g = graph([(1, 'Apple', (0, 0, 0), (0.1, 0.1, 0.1), {(0, 0, 0), (1, 0, 0), (1, 0, 1)}),
               (2, 'Bowl', (1, 0, 0), (0.2, 0.2, 0.1), {(0, 0, 0)})])
    assert diversity(g) == 4
    assert score(m, g, 7) == pytest.approx(sim + 0.001 * 4 - 0.001 * 7)
    assert reward(score(m, g, 8), score(m, g, 7)) == pytest.approx(-0.001)


def test_results_table_averages_per_episode_values():
    def metrics(p, r):
        f1 = 2 * p * r / (p + r)
        return GraphMetrics(p, r, f1, p / 2, r / 2, f1 / 2, 0, 0, 0, 0, 0, 0)
    table = ResultsTable()
    table.add('random', 20, metrics(1.0, 0.2))
    table.add('random', 30, metrics(1.0, 0.6))
    table.add('ours', 10, metrics(0.5, 0.5))
    summary = table.summary()
    assert list(summary) == ['random', 'ours']
    assert summary['random']['NoS'] == pytest.approx(25)
    assert summary['random']['R_node'] == pytest.approx(0.4)
    # the mean of per-episode F1 values, not the F1 of the mean P and R
    assert summary['random']['F1_node'] == pytest.approx((2 * 0.2 / 1.2 + 2 * 0.6 / 1.6) / 2)
    assert summary['random']['episodes'] == 2
    text = table.to_text('Table 1')
    assert text.splitlines()[0] == 'Table 1' and 'F1_edge' in text and 'ours' in text
    csv_text = table.to_csv()
    assert csv_text.splitlines()[0] == 'method,episodes,NoS,P_node,R_node,F1_node,P_edge,R_edge,F1_edge'
    assert csv_text.splitlines()[2].startswith('ours,1,10.000000,0.500000')
    assert average([EpisodeResult('x', 4, metrics(1.0, 1.0))])['P_edge'] == pytest.approx(0.5)
    with pytest.raises(MetricsError):
        average([])


def test_bad_rules_are_named():
    with pytest.raises(MetricsError, match='nearest'):
        MatchRule('nearest')
    with pytest.raises(MetricsError, match='margin'):
        MatchRule(margin=-1)


def _f1(value: float) -> GraphMetrics:
    return GraphMetrics(value, value, value, value, value, value, 0, 0, 0, 0, 0, 0)


def test_bootstrap_intervals_resample_scenes_and_pair_the_episodes_of_two_methods():
    table = ResultsTable()
    for s, level in enumerate([0.3, 0.5, 0.7, 0.9]):      # scenes differ a lot, the two methods by 0.05 everywhere
        for k in range(3):
            table.add('a', 10, _f1(level + 0.01 * k), f'scene{s}')
            table.add('b', 12, _f1(level + 0.01 * k + 0.05), f'scene{s}')
    table.add('c', 10, _f1(0.5), 'scene0')
    low, high = table.intervals('a')['F1_node']
    assert low < table.summary()['a']['F1_node'] < high and high - low > 0.2      # the scenes' spread
    mean, dlow, dhigh = table.difference('b', 'a')['F1_edge']
    assert mean == pytest.approx(0.05) and dlow == pytest.approx(0.05) and dhigh == pytest.approx(0.05)
    assert table.difference('b', 'a')['NoS'][0] == pytest.approx(2.0)
    assert table.intervals('c')['F1_node'] == (0.5, 0.5)
    with pytest.raises(MetricsError, match='not paired'):
        table.difference('c', 'a')
    text = table.intervals_text(versus='a')
    assert '0.050 ±0.000' in next(line for line in text.splitlines() if line.startswith('b - a'))
    assert 'not paired' in next(line for line in text.splitlines() if line.startswith('c - a'))
