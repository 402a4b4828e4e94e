"""The node verifier: a learned check of whether a fused node is a real object of its label.

A learned detector's false positives that repeat (a cabinet door called a drawer from several
views, a wrong class on a large surface) gather existence evidence faster than misses remove it,
so the evidence rule alone lets the global graph's precision fall as views accumulate
(docs/sggen.md). The verifier looks at what the fusion knows of a node, not at one detection: how
often and how confidently it was detected, how much its class votes agree, its size, height and
point count, and how reliable its label is for this detector. A logistic model of these features,
fitted on the fused graphs of the validation floorplans (``essg detector verifier``), gives the
probability that the node matches a ground-truth object of its label. The fusion publishes a
confirmed node only while that probability reaches ``verifier_threshold`` (FusionParams).

The model is tied to a detector: its samples are that detector's fused nodes. Plain numpy at run
time; its file (``.npz`` of plain arrays, loaded without pickle) holds the weights and the per-label
tables (27 KB for the segment detector's).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from essg_common.files import atomic_path, read_arrays
from essg_common.share import package_root, share_dir
from essg_graph.errors import EssgGraphError
from essg_graph.scene_graph import ObjectNode

FORMAT = 'essg-node-verifier-1'
FEATURES = (
    'evidence',            # existence evidence (hits x score - misses, capped)
    'label_share',         # the label's share of the class votes
    'vote_entropy',        # entropy of the normalised class votes / log(classes)
    'log_observations',    # log(1 + frames that detected it)
    'log_viewpoints',      # log(1 + distinct viewpoints that detected it)
    'log_points',          # log(1 + stored points)
    'log_vote_mass',       # log(1 + accumulated class votes: score x points)
    'log_mass_per_view',   # log(1 + votes per detecting frame)
    'log_size_min',        # log(0.01 + the box's extents), smallest to largest
    'log_size_mid',
    'log_size_max',
    'center_height',       # metres above the map origin (the floor in the simulator)
    'bottom_height',
    'contained_any',       # the largest share of its box inside another confirmed node's box
    'contained_similar',   # ... inside one whose label is its own or whose class votes overlap its own
    'log_frames',          # log(1 + local graphs fused so far, at most MAX_FRAMES): false nodes pile up in long runs
    'label_prior',         # log-odds that a node of this label is right, fitted per label
    'size_misfit',         # mean log(1 + z^2) of the box's log extents against real nodes of its label
    'height_misfit',       # log(1 + z^2) of its centre height against real nodes of its label
)
MAX_FRAMES = 2500          # the run length is held beyond the longest runs fitted (Traverse: 2304 local graphs)
LABEL_FEATURES = 3         # the last three: from the label and the fitted per-label tables
GEOMETRY = (8, 9, 10, 11)  # node_features indices of the label geometry: log extents (3), centre height


class NodeVerifierError(EssgGraphError, ValueError):
    """A verifier file that cannot be used."""


def node_features(node: ObjectNode, evidence: float, stored_points: int, contained_any: float = 0.0,
                  contained_similar: float = 0.0, frames: int = 0) -> list[float]:
    """The verifier's features of one node that do not need its fitted tables (FEATURES[:-LABEL_FEATURES]).

    ``contained_*``: what the fusion measures of the node's box against the other confirmed nodes; ``frames``: the
    local graphs fused since the graph began.
    """
    votes = np.fromiter(node.class_scores.values(), float, len(node.class_scores))
    total = float(votes.sum())
    if total > 0 and len(votes) > 1:
        p = votes[votes > 0] / total
        entropy = float(-(p * np.log(p)).sum() / math.log(len(votes)))
    else:
        entropy = 0.0
    observations = max(len(node.observed_steps), 1)
    sizes = sorted(node.box.size)
    cz, hz = node.box.center[2], node.box.size[2] / 2
    return [float(evidence), float(node.score), entropy, math.log1p(observations), math.log1p(len(node.viewpoints)),
            math.log1p(stored_points), math.log1p(total), math.log1p(total / observations),
            math.log(0.01 + sizes[0]), math.log(0.01 + sizes[1]), math.log(0.01 + sizes[2]), cz, cz - hz,
            float(contained_any), float(contained_similar), math.log1p(min(frames, MAX_FRAMES))]


@dataclass
class NodeVerifier:
    """Logistic regression on standardised FEATURES.

    ``label_prior`` maps labels to their log-odds feature; ``geometry`` maps labels to the mean and
    standard deviation (2, 4) of the real nodes' log extents and centre height (unknown labels:
    ``default_geometry``).
    """

    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    bias: float
    label_prior: dict[str, float]
    default_prior: float
    geometry: dict[str, np.ndarray]
    default_geometry: np.ndarray
    detector: str = ''

    def design(self, features: np.ndarray, labels: list[str]) -> np.ndarray:
        """All FEATURES of rows of node_features and their labels (N, len(FEATURES))."""
        x = np.asarray(features, float).reshape(len(labels), -1)
        prior = np.fromiter((self.label_prior.get(lab, self.default_prior) for lab in labels), float, len(labels))
        geo = np.stack([self.geometry.get(lab, self.default_geometry) for lab in labels]).reshape(len(labels), 2, 4)
        z2 = np.log1p(((x[:, GEOMETRY] - geo[:, 0]) / geo[:, 1]) ** 2)    # log: one odd extent does not dominate
        return np.column_stack([x, prior, z2[:, :3].mean(axis=1), z2[:, 3]])

    def probabilities(self, features: np.ndarray, labels: list[str]) -> np.ndarray:
        """P(real object of its label) for rows of node_features and their labels."""
        z = ((self.design(features, labels) - self.mean) / self.scale) @ self.weights + self.bias
        return 1.0 / (1.0 + np.exp(-np.clip(z, -30.0, 30.0)))

    def save(self, path: Path) -> Path:
        """Write the verifier as plain arrays (np.load without pickle reads it)."""
        path = Path(path)
        labels = sorted(self.label_prior)
        geo_labels = sorted(self.geometry)
        with atomic_path(path) as tmp:
            np.savez(tmp, format=np.array(FORMAT), features=np.array(FEATURES), mean=self.mean, scale=self.scale,
                     weights=self.weights, bias=np.array(self.bias), labels=np.array(labels, dtype=str),
                     priors=np.array([self.label_prior[lab] for lab in labels], float),
                     default_prior=np.array(self.default_prior), geometry_labels=np.array(geo_labels, dtype=str),
                     geometry=np.array([self.geometry[lab] for lab in geo_labels], float).reshape(-1, 2, 4),
                     default_geometry=np.asarray(self.default_geometry, float), detector=np.array(self.detector))
        return path

    @classmethod
    def load(cls, path: str | Path) -> NodeVerifier:
        """Read a verifier file; NodeVerifierError names what is wrong with it."""
        path = Path(path)
        a = read_arrays(path, NodeVerifierError, 'node verifier', FORMAT)
        if any(k not in a for k in ('features', 'mean', 'scale', 'weights', 'bias', 'labels', 'priors',
                                    'default_prior', 'geometry_labels', 'geometry', 'default_geometry', 'detector')):
            raise NodeVerifierError(f'node verifier {path}: arrays are missing')
        if tuple(a['features'].tolist()) != FEATURES:
            raise NodeVerifierError(f'node verifier {path} was fitted on other features: retrain it')
        n = len(FEATURES)
        if any(a[k].shape != (n,) for k in ('mean', 'scale', 'weights')) or not np.all(a['scale'] > 0):
            raise NodeVerifierError(f'node verifier {path}: weights of the wrong shape or a zero scale')
        geometry = np.asarray(a['geometry'], float)
        if geometry.shape != (len(a['geometry_labels']), 2, 4) or a['default_geometry'].shape != (2, 4) \
                or not (np.all(geometry[:, 1] > 0) and np.all(a['default_geometry'][1] > 0)):
            raise NodeVerifierError(f'node verifier {path}: label geometry of the wrong shape or a zero spread')
        values = [a['mean'], a['scale'], a['weights'], a['bias'], a['priors'], a['default_prior'], geometry,
                  a['default_geometry']]
        if not all(np.all(np.isfinite(v)) for v in values):
            raise NodeVerifierError(f'node verifier {path}: weights are not finite')
        return cls(a['mean'].astype(float), a['scale'].astype(float), a['weights'].astype(float), float(a['bias']),
                   dict(zip(a['labels'].tolist(), a['priors'].astype(float).tolist())),
                   float(a['default_prior']), dict(zip(a['geometry_labels'].tolist(), geometry)),
                   a['default_geometry'].astype(float), str(a['detector']))


def verifier_path(name: str) -> Path:
    """The file of a node_verifier parameter: a shipped name (``segments``: models/node_verifier_segments.npz)
    or a path."""
    if '/' in name or name.endswith('.npz'):
        return Path(name).expanduser()
    return share_dir('essg_graph', package_root(__file__)) / 'models' / f'node_verifier_{name}.npz'


# The shipped verifier of each detector name (the perception node's, or essg evaluate's cached nodes).
SHIPPED_VERIFIERS = {'learned': 'segments', 'segments': 'segments', 'sggen': 'segments'}


def verifier_for(detector: str, choice: str = 'auto') -> str:
    """The node_verifier parameter of a run: ``choice`` itself, '' for 'none', and for 'auto' the shipped
    verifier of ``detector`` (the segment detector's for SGGen, none for RelCls: docs/fusion.md)."""
    if choice == 'auto':
        return SHIPPED_VERIFIERS.get(detector, '')
    return '' if choice == 'none' else choice


_LOADED: dict[tuple[str, int], NodeVerifier] = {}


def load_verifier(name: str) -> NodeVerifier:
    """The verifier of ``verifier_path(name)``, read once per file version (every episode's fusion shares it)."""
    path = verifier_path(name)
    try:
        key = (str(path.resolve()), path.stat().st_mtime_ns)
    except OSError:
        raise NodeVerifierError(f'node verifier {path} does not exist') from None
    if key not in _LOADED:
        _LOADED[key] = NodeVerifier.load(path)
    return _LOADED[key]


def label_priors(labels: list[str], real: np.ndarray, strength: float = 10.0) -> tuple[dict[str, float], float]:
    """Per label, the smoothed log-odds that its nodes are real (shrunk towards the overall rate by ``strength``)."""
    real = np.asarray(real, float)
    base = float(np.clip(real.mean() if len(real) else 0.5, 1e-3, 1 - 1e-3))
    priors = {}
    for lab in sorted(set(labels)):
        mask = np.fromiter((x == lab for x in labels), bool, len(labels))
        rate = (real[mask].sum() + strength * base) / (mask.sum() + strength)
        priors[lab] = math.log(rate / (1 - rate))
    return priors, math.log(base / (1 - base))


def label_geometry(features: np.ndarray, labels: list[str], real: np.ndarray,
                   strength: float = 10.0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Per label, the mean and spread (2, 4) of its real nodes' GEOMETRY features, shrunk towards all real nodes'."""
    x = np.asarray(features, float)[:, GEOMETRY]
    real = np.asarray(real, bool)
    labels_arr = np.array(labels, dtype=str)
    ref = x[real] if real.any() else x
    g_mean, g_var = ref.mean(axis=0), ref.var(axis=0) + 1e-4
    tables = {}
    for lab in sorted(set(labels)):
        own = x[real & (labels_arr == lab)]
        n = len(own)
        mean = (own.sum(axis=0) + strength * g_mean) / (n + strength)
        var = (((own - mean) ** 2).sum(axis=0) + strength * g_var) / (n + strength)
        tables[lab] = np.stack([mean, np.sqrt(var)])
    return tables, np.stack([g_mean, np.sqrt(g_var)])


def fit_verifier(features: np.ndarray, labels: list[str], real: np.ndarray, *, weights: np.ndarray | None = None,
                 l2: float = 1.0, detector: str = '', iterations: int = 50) -> NodeVerifier:
    """Fit the label tables, then the logistic model by Newton's method (L2 on the standardised weights)."""
    priors, default = label_priors(labels, real)
    geometry, default_geometry = label_geometry(features, labels, real)
    n = len(FEATURES)
    model = NodeVerifier(np.zeros(n), np.ones(n), np.zeros(n), 0.0, priors, default, geometry, default_geometry,
                         detector)
    x = model.design(features, labels)
    y = np.asarray(real, float)
    w_sample = np.ones(len(y)) if weights is None else np.asarray(weights, float)
    mean, scale = x.mean(axis=0), x.std(axis=0)
    scale[scale < 1e-9] = 1.0
    z = np.column_stack([(x - mean) / scale, np.ones(len(y))])
    beta = np.zeros(z.shape[1])
    reg = np.full(z.shape[1], l2)
    reg[-1] = 0.0
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-np.clip(z @ beta, -30, 30)))
        grad = z.T @ (w_sample * (p - y)) + reg * beta
        hess = (z * (w_sample * p * (1 - p))[:, None]).T @ z + np.diag(reg + 1e-9)
        step = np.linalg.solve(hess, grad)
        beta -= step
        if np.abs(step).max() < 1e-8:
            break
    model.mean, model.scale, model.weights, model.bias = mean, scale, beta[:-1], float(beta[-1])
    return model
