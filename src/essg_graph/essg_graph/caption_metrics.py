"""Caption metrics: BLEU against the ground truth graph's caption, and object and relation recall.

The reference caption of a scene is ``describe(gt_graph)``, written by the same module as the
hypothesis. Object and relation mentions are read back from the text (``parse_caption``) with
the grammar of ``essg_graph.captioning``, so a metric only credits what a caption says.

- BLEU: sacreBLEU, default 13a tokenisation. Per episode the sentence-level score (exponential
  smoothing, sacreBLEU's default for sentences); over episodes both the mean of those and the
  corpus-level score (pooled n-gram counts, the usual figure in captioning papers).
- Object recall: the reference's object mentions (class with count: "two chairs" is 2 chairs)
  found in the hypothesis, matched per class: sum_c min(hyp_c, ref_c) / sum_c ref_c.
- Relation recall: the reference's relation statements, as (subject class, predicate, object
  class) triples with multiplicity ("two books are on the desk" is 2 triples), found in the
  hypothesis, matched the same way.
- Precision: the same matches over the hypothesis' own mentions. A ratio with nothing to count
  (no reference mention for recall, no hypothesis mention for precision) is 1.0.
"""
from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field

import sacrebleu

from essg_graph.captioning import NUMBER_WORDS, VERB_PHRASES, caption_text, describe, humanize, plural
from essg_graph.errors import EssgGraphError
from essg_graph.labels import OBJECT_CLASSES
from essg_graph.scene_graph import SceneGraph


class CaptionMetricError(EssgGraphError, ValueError):
    """Scores were asked without a hypothesis or without a reference."""


# reading a caption back ----------------------------------------------------------------------------
def _lexicon() -> dict[str, tuple[str, bool]]:
    """Lower-case noun phrase -> (class, plural?) for every class, singular and plural."""
    out: dict[str, tuple[str, bool]] = {}
    for label in OBJECT_CLASSES:
        for phrase, is_plural in ((humanize(label), False), (plural(humanize(label)), True)):
            key = phrase.lower()
            if key in out and out[key][0] != label:
                raise AssertionError(f'{label} and {out[key][0]} both read {key!r}')
            out[key] = (label, is_plural)
    return out


LEXICON = _lexicon()
_NUMBERS = {w: i for i, w in enumerate(NUMBER_WORDS)}
_PLACES = ('room', 'kitchen', 'living room', 'bedroom', 'bathroom')
_INTRO = re.compile(rf'^the (?:{"|".join(_PLACES)}) (?:also )?has (.+)$')
_ROOM = re.compile(r'^it looks (?:more )?like an? (.+?)(?: than an? .+)?$')
_CORRECTION = re.compile(r'^(.+?) is actually (.+)$')
_VERBS = sorted({v: k for k, v in VERB_PHRASES.items()}, key=len, reverse=True)
_VERB_TO_PREDICATE = {v: k for k, v in VERB_PHRASES.items()}
_RELATION = re.compile(rf'^(.+?) (?:is|are)(?: also)? ({"|".join(_VERBS)}) (.+)$')
_SENTENCE_END = re.compile(r'(?<=\.)\s+')


@dataclass(frozen=True)
class Mention:
    """A noun phrase read back: ``count`` objects of ``label``; ``new`` when it introduces them."""

    label: str
    count: int
    new: bool


def _number(word: str) -> int | None:
    return _NUMBERS.get(word, int(word) if word.isdigit() else None)


def _noun(phrase: str, want_plural: bool) -> str | None:
    entry = LEXICON.get(phrase)
    return entry[0] if entry is not None and entry[1] == want_plural else None


def parse_mention(phrase: str) -> Mention | None:
    """Read one noun phrase of the caption grammar ('two more chairs', 'one of the desks'), else None."""
    words = phrase.strip().lower().split(' ')
    head, rest = words[0], ' '.join(words[1:])
    if head in ('a', 'an', 'another'):
        label = _noun(rest, False)
        return Mention(label, 1, True) if label else None
    if head == 'the':
        label = _noun(rest, False)
        if label:
            return Mention(label, 1, False)
        label = _noun(rest, True)
        if label:  # 'the countertops': landmarks of a relation, several of them
            return Mention(label, 2, False)
        n = _number(words[1]) if len(words) > 2 else None
        label = _noun(' '.join(words[2:]), True) if n else None
        return Mention(label, n, False) if label else None
    n = _number(head)
    if n is None or len(words) < 2:
        return None
    if words[1:3] == ['of', 'the']:
        label = _noun(' '.join(words[3:]), True)
        return Mention(label, n, False) if label else None
    if words[1] == 'more':
        rest = ' '.join(words[2:])
    label = _noun(rest, True)
    return Mention(label, n, True) if label and n >= 2 else None


def _mentions(phrase_list: str) -> list[Mention] | None:
    out = [parse_mention(p) for p in re.split(r', | and ', phrase_list)]
    return None if any(m is None for m in out) else out


@dataclass
class ParsedCaption:
    """What a caption says: objects introduced per class, relation triples, room types, unread sentences."""

    objects: Counter = field(default_factory=Counter)
    relations: list[tuple[str, str, str]] = field(default_factory=list)
    rooms: list[str] = field(default_factory=list)
    unparsed: list[str] = field(default_factory=list)

    @property
    def relation_counts(self) -> Counter:
        """How many times the caption states each (subject, predicate, object) triple."""
        return Counter(self.relations)


def split_sentences(text: str) -> list[str]:
    """The sentences of ``text`` (split after each full stop), without empty ones."""
    return [s for s in _SENTENCE_END.split(text.strip()) if s]


def parse_caption(text: str) -> ParsedCaption:
    """Read a caption of ``essg_graph.captioning`` back into object counts and relation triples.

    A correction ("the chair is actually an armchair") moves one object from the old class to
    the new; when the reference was unambiguous ("the chair": the only one), the triples said
    about it are renamed too. Sentences outside the grammar are kept in ``unparsed``.
    """
    parsed = ParsedCaption()
    for raw in split_sentences(text):
        s = raw.rstrip('.').strip()
        low = s.lower()
        if (m := _INTRO.match(low)) and (mentions := _mentions(m.group(1))) and all(x.new for x in mentions):
            for x in mentions:
                parsed.objects[x.label] += x.count
        elif m := _ROOM.match(low):
            parsed.rooms.append(m.group(1))
        elif (m := _CORRECTION.match(low)) and (old := parse_mention(m.group(1))) and \
                (new := parse_mention(m.group(2))) and not old.new and new.new:
            parsed.objects[old.label] -= 1
            parsed.objects[new.label] += 1
            if m.group(1).startswith('the '):
                parsed.relations = [tuple(new.label if c == old.label and i != 1 else c for i, c in enumerate(t))
                                    for t in parsed.relations]
        elif (m := _RELATION.match(low)) and (subjects := _mentions(m.group(1))) and \
                (obj := parse_mention(m.group(3))) is not None:
            predicate = _VERB_TO_PREDICATE[m.group(2)]
            for x in subjects:
                if x.new:
                    parsed.objects[x.label] += x.count
                parsed.relations += [(x.label, predicate, obj.label)] * x.count
        else:
            parsed.unparsed.append(raw)
    parsed.objects = Counter({k: v for k, v in parsed.objects.items() if v > 0})
    return parsed


# scores --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CaptionScores:
    """The scores of one caption against its reference (one episode)."""

    bleu: float                  # sentence-level sacreBLEU, 0-100
    object_recall: float         # 0-1
    object_precision: float
    relation_recall: float
    relation_precision: float
    objects_matched: int
    objects_reference: int
    objects_hypothesis: int
    relations_matched: int
    relations_reference: int
    relations_hypothesis: int
    words: int                   # length of the hypothesis
    sentences: int

    def as_dict(self) -> dict:
        """The scores as a plain dict (field name -> value)."""
        return asdict(self)


def _ratio(num: int, den: int) -> float:
    return num / den if den else 1.0


def _matched(hyp: Counter, ref: Counter) -> int:
    return sum(min(n, hyp[k]) for k, n in ref.items())


def sentence_bleu(hypothesis: str, reference: str) -> float:
    """sacreBLEU of one caption (100 when both are empty: they are identical)."""
    if not hypothesis.strip() and not reference.strip():
        return 100.0
    return float(sacrebleu.sentence_bleu(hypothesis, [reference]).score)


def corpus_bleu(hypotheses: list[str], references: list[str]) -> float:
    """sacreBLEU over episodes (pooled n-gram statistics), one reference per hypothesis."""
    if len(hypotheses) != len(references):
        raise CaptionMetricError(f'{len(hypotheses)} hypotheses but {len(references)} references')
    if not hypotheses:
        return float('nan')
    return float(sacrebleu.corpus_bleu(list(hypotheses), [list(references)]).score)


def reference_caption(gt_graph: SceneGraph) -> str:
    """The reference caption of a scene: the one-shot caption of its ground-truth graph."""
    return caption_text(describe(gt_graph))


def caption_scores(hypothesis: str | None, reference: str | None = None, gt_graph: SceneGraph | None = None,
                   pred_graph: SceneGraph | None = None) -> CaptionScores:
    """Score a caption against a reference.

    ``hypothesis``: the caption (e.g. the streaming caption at the end of the episode); when
    None, the one-shot caption of ``pred_graph`` (the final predicted graph). ``reference``:
    the reference text; when None, ``reference_caption(gt_graph)``.
    """
    if hypothesis is None:
        if pred_graph is None:
            raise CaptionMetricError('caption_scores needs a hypothesis or a pred_graph')
        hypothesis = caption_text(describe(pred_graph))
    if reference is None:
        if gt_graph is None:
            raise CaptionMetricError('caption_scores needs a reference or a gt_graph')
        reference = reference_caption(gt_graph)
    hyp, ref = parse_caption(hypothesis), parse_caption(reference)
    hyp_rel, ref_rel = hyp.relation_counts, ref.relation_counts
    objects_matched, relations_matched = _matched(hyp.objects, ref.objects), _matched(hyp_rel, ref_rel)
    n_obj_ref, n_obj_hyp = sum(ref.objects.values()), sum(hyp.objects.values())
    n_rel_ref, n_rel_hyp = sum(ref_rel.values()), sum(hyp_rel.values())
    return CaptionScores(
        bleu=sentence_bleu(hypothesis, reference),
        object_recall=_ratio(objects_matched, n_obj_ref), object_precision=_ratio(objects_matched, n_obj_hyp),
        relation_recall=_ratio(relations_matched, n_rel_ref),
        relation_precision=_ratio(relations_matched, n_rel_hyp),
        objects_matched=objects_matched, objects_reference=n_obj_ref, objects_hypothesis=n_obj_hyp,
        relations_matched=relations_matched, relations_reference=n_rel_ref, relations_hypothesis=n_rel_hyp,
        words=len(hypothesis.split()), sentences=len(split_sentences(hypothesis)))


# over episodes -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CaptionSummary:
    """Caption scores over episodes: means of the per-episode scores, corpus BLEU, pooled recalls."""

    episodes: int
    bleu: float                  # mean sentence BLEU
    corpus_bleu: float
    object_recall: float         # mean over episodes
    object_precision: float
    relation_recall: float
    relation_precision: float
    pooled_object_recall: float  # sum of matches / sum of reference mentions over all episodes
    pooled_relation_recall: float
    words: float                 # mean caption length

    def as_dict(self) -> dict:
        """The summary as a plain dict (field name -> value)."""
        return asdict(self)


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else float('nan')


def summarize(scores: list[CaptionScores], hypotheses: list[str] | None = None,
              references: list[str] | None = None) -> CaptionSummary:
    """Average per-episode scores; corpus BLEU needs the texts (NaN without them)."""
    pooled = (lambda m, r: _ratio(sum(getattr(s, m) for s in scores), sum(getattr(s, r) for s in scores))) \
        if scores else (lambda m, r: float('nan'))
    return CaptionSummary(
        episodes=len(scores), bleu=_mean([s.bleu for s in scores]),
        corpus_bleu=corpus_bleu(hypotheses, references) if hypotheses is not None and references is not None
        else float('nan'),
        object_recall=_mean([s.object_recall for s in scores]),
        object_precision=_mean([s.object_precision for s in scores]),
        relation_recall=_mean([s.relation_recall for s in scores]),
        relation_precision=_mean([s.relation_precision for s in scores]),
        pooled_object_recall=pooled('objects_matched', 'objects_reference'),
        pooled_relation_recall=pooled('relations_matched', 'relations_reference'),
        words=_mean([float(s.words) for s in scores]))


class CaptionEvaluator:
    """Collects the caption of each episode of one policy (``add``) and summarises them.

        ev = CaptionEvaluator()
        for episode in episodes:
            ev.add(final_caption, gt_graph=episode.ground_truth, key=episode.name)
        print(ev.summary().as_dict())
    """

    def __init__(self) -> None:
        self.keys: list[str] = []
        self.hypotheses: list[str] = []
        self.references: list[str] = []
        self.scores: list[CaptionScores] = []

    def add(self, hypothesis: str | None, reference: str | None = None, *, gt_graph: SceneGraph | None = None,
            pred_graph: SceneGraph | None = None, key: str = '') -> CaptionScores:
        """Score one episode (arguments as ``caption_scores``) and keep it for the summary."""
        if hypothesis is None and pred_graph is not None:
            hypothesis = caption_text(describe(pred_graph))
        if reference is None and gt_graph is not None:
            reference = reference_caption(gt_graph)
        scores = caption_scores(hypothesis, reference)
        self.keys.append(key or str(len(self.keys)))
        self.hypotheses.append(hypothesis)
        self.references.append(reference)
        self.scores.append(scores)
        return scores

    def summary(self) -> CaptionSummary:
        """The summary of the episodes added so far (corpus BLEU included)."""
        return summarize(self.scores, self.hypotheses, self.references)

    def rows(self) -> list[dict]:
        """One dict per episode: its key and scores (for a table or a CSV)."""
        return [{'episode': k, **s.as_dict()} for k, s in zip(self.keys, self.scores)]


def mean_scores(scores: Iterable[CaptionScores]) -> CaptionSummary:
    """``summarize`` without the texts (no corpus BLEU)."""
    return summarize(list(scores))
