"""Caption metrics on hand-computed cases: reading captions back, BLEU, object and relation recall, averages."""
from collections import Counter

import pytest
from test_captioning import graph, node, study

from essg_graph.caption_metrics import (
    CaptionEvaluator,
    CaptionMetricError,
    caption_scores,
    corpus_bleu,
    parse_caption,
    parse_mention,
    reference_caption,
    summarize,
)
from essg_graph.captioning import Captioner, describe, select_statements

REF = ('The room has a desk. Two books and a laptop are on the desk. Two chairs are next to the desk. '
       'A floor lamp is next to the bed. The room also has a bed.')


def test_noun_phrases_read_back():
    m = parse_mention
    assert (m('a desk').label, m('a desk').count, m('a desk').new) == ('Desk', 1, True)
    assert (m('two more knives').label, m('two more knives').count, m('two more knives').new) == ('Knife', 2, True)
    assert (m('another chair').count, m('another chair').new) == (1, True)
    assert (m('the TV stand').label, m('the TV stand').new) == ('TVStand', False)
    assert (m('one of the desks').label, m('one of the desks').count, m('one of the desks').new) == ('Desk', 1, False)
    assert (m('the two books').count, m('the two books').new) == (2, False)
    assert m('three of the loaves of bread').label == 'Bread'
    assert m('the countertops').label == 'CounterTop'
    assert m('a kitchen') is None and m('two desk') is None and m('a chairs') is None


def test_parse_caption_counts_objects_once_and_expands_relations():
    parsed = parse_caption(REF)
    assert parsed.objects == Counter({'Desk': 1, 'Book': 2, 'Laptop': 1, 'Chair': 2, 'FloorLamp': 1, 'Bed': 1})
    assert parsed.relation_counts == Counter({('Book', 'on', 'Desk'): 2, ('Laptop', 'on', 'Desk'): 1,
                                              ('Chair', 'next_to', 'Desk'): 2, ('FloorLamp', 'next_to', 'Bed'): 1})
    assert parsed.unparsed == []
    odd = parse_caption('It looks like a kitchen. The weather is fine. The room has a unicorn.')
    assert odd.rooms == ['kitchen'] and len(odd.unparsed) == 2 and not odd.objects


def test_corrections_move_an_object_and_rename_unambiguous_triples():
    parsed = parse_caption('The room has a desk. A chair is next to the desk. The chair is actually an armchair.')
    assert parsed.objects == Counter({'Desk': 1, 'ArmChair': 1})
    assert parsed.relations == [('ArmChair', 'next_to', 'Desk')]
    ambiguous = parse_caption('The room has a desk. Two chairs are next to the desk. '
                              'One of the chairs is actually an armchair.')
    assert ambiguous.objects == Counter({'Desk': 1, 'Chair': 1, 'ArmChair': 1})
    assert ambiguous.relation_counts == Counter({('Chair', 'next_to', 'Desk'): 2})  # which one is unknown


def test_identical_captions_score_perfectly():
    s = caption_scores(REF, REF)
    assert s.bleu == pytest.approx(100.0)
    assert (s.object_recall, s.object_precision, s.relation_recall, s.relation_precision) == (1.0, 1.0, 1.0, 1.0)
    assert (s.objects_reference, s.relations_reference, s.sentences) == (8, 6, 5)


def test_recall_and_precision_by_class_and_count():
    hyp = 'The room has a desk and three chairs. A laptop is on the desk. One of the chairs is next to the desk.'
    s = caption_scores(hyp, REF)
    # objects: desk 1/1, chair min(3, 2) = 2, laptop 1 -> 4 of the reference's 8; 5 said
    assert (s.objects_matched, s.objects_reference, s.objects_hypothesis) == (4, 8, 5)
    assert s.object_recall == pytest.approx(0.5) and s.object_precision == pytest.approx(0.8)
    # relations: laptop on desk 1, chair next to desk min(1, 2) = 1 -> 2 of 6; 2 said
    assert (s.relations_matched, s.relations_reference, s.relations_hypothesis) == (2, 6, 2)
    assert s.relation_recall == pytest.approx(2 / 6) and s.relation_precision == 1.0


def test_sentence_bleu_matches_the_hand_computed_value():
    # 13a tokens: hyp 6, ref 9; n-gram precisions 6/6, 5/5, 3/4, 1/3; brevity penalty exp(1 - 9/6)
    s = caption_scores('The room has a desk.', 'The room has a bed and a desk.')
    expected = 100 * (1 * 1 * 0.75 * (1 / 3)) ** 0.25 * 2.718281828459045 ** (1 - 9 / 6)
    assert s.bleu == pytest.approx(expected, rel=1e-6)


def test_empty_captions():
    s = caption_scores('', '')
    assert s.bleu == 100.0 and s.object_recall == 1.0 and s.relation_recall == 1.0
    s = caption_scores('', REF)
    assert s.bleu == 0.0 and s.object_recall == 0.0 and s.object_precision == 1.0 and s.words == 0


def test_reference_is_the_one_shot_caption_of_the_ground_truth():
    gt = study()
    assert reference_caption(gt) == ' '.join(describe(gt))
    assert caption_scores(None, gt_graph=gt, pred_graph=gt).object_recall == 1.0
    partial = caption_scores(None, gt_graph=gt, pred_graph=study([1, 2, 5]))
    assert partial.object_recall == pytest.approx(3 / 8) and partial.object_precision == 1.0
    with pytest.raises(CaptionMetricError):
        caption_scores(None, REF)
    with pytest.raises(CaptionMetricError):
        caption_scores(REF)


@pytest.mark.parametrize('keep', [None, [1, 2, 5], [1, 7, 8], [3, 4]])
def test_captions_read_back_to_their_graph(keep):
    """Every object is counted once and every said statement is read back, for one-shot and streamed captions."""
    g = study(keep)
    parsed = parse_caption(' '.join(describe(g)))
    assert parsed.objects == Counter(g.labels())
    said = Counter((g.nodes[st.subject].label, st.predicate, g.nodes[st.object].label) for st in select_statements(g))
    assert parsed.relation_counts == said
    c = Captioner()
    for step in ([1], [1, 5], [1, 5, 6, 2], None):
        c.update(study(step))
    assert parse_caption(c.caption).objects == Counter(study().labels())


def test_streamed_caption_with_a_relabel_counts_the_final_labels():
    c = Captioner()
    c.update(study([1, 5]))
    g = study([1, 5, 2])
    g.nodes[5].label = 'ArmChair'
    c.update(g)
    parsed = parse_caption(c.caption)
    assert parsed.objects == Counter({'Desk': 1, 'ArmChair': 1, 'Laptop': 1})
    assert ('ArmChair', 'next_to', 'Desk') in parsed.relations


def test_summary_over_episodes_means_and_pools():
    ev = CaptionEvaluator()
    a = ev.add(REF, REF, key='perfect')
    b = ev.add('The room has a desk.', REF, key='poor')
    sm = ev.summary()
    assert sm.episodes == 2
    assert sm.object_recall == pytest.approx((1.0 + 1 / 8) / 2)
    assert sm.pooled_object_recall == pytest.approx((8 + 1) / 16)
    assert sm.relation_recall == pytest.approx(0.5) and sm.pooled_relation_recall == pytest.approx(0.5)
    assert sm.bleu == pytest.approx((a.bleu + b.bleu) / 2)
    assert sm.corpus_bleu == pytest.approx(corpus_bleu([REF, 'The room has a desk.'], [REF, REF]))
    assert [r['episode'] for r in ev.rows()] == ['perfect', 'poor']
    assert summarize([]).episodes == 0
    with pytest.raises(CaptionMetricError):
        corpus_bleu(['a'], [])


def test_graphs_without_relations_still_score():
    gt = graph([node(1, 'Desk'), node(2, 'Chair', 2)])
    s = caption_scores(None, gt_graph=gt, pred_graph=graph([node(1, 'Desk')]))
    assert s.relations_reference == 0 and s.relation_recall == 1.0 and s.object_recall == 0.5


def test_essg_caption_command_streams_files_and_scores(tmp_path, capsys):
    from essg_bringup.cli import main
    paths = [str(study(keep).save_json(tmp_path / f'step{i}.json')) for i, keep in enumerate([[1, 2, 5], None])]
    assert main(['caption', *paths, '--reference', paths[-1], '--json']) == 0
    import json
    out = json.loads(capsys.readouterr().out)
    assert out['steps'][0]['new'] == ['The room has a desk.', 'A laptop is on the desk.',
                                      'A chair is next to the desk.']
    assert out['scores']['object_recall'] == 1.0 and out['reference'] == reference_caption(study())
    assert main(['caption', str(tmp_path / 'missing.json')]) == 1
    assert 'missing.json' in capsys.readouterr().err
