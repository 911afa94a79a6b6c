"""Learned detectors as plain arrays: tree ensembles that load without pickle or code execution.

A model is a random forest (the mean of the trees' leaf probabilities) or gradient boosting (a
logistic of the base score plus the learning-rate-weighted sum of the trees' leaf values), stored
as the flat node arrays of all its trees in one ``.npz`` (read with ``allow_pickle=False``) with a
JSON header inside: the format and its version, the feature set and its feature names, the decision
threshold, and the provenance (data, settings, scores). Prediction walks every tree for every
sample at once, one numpy step per tree level.

A model is refused (``ModelError``, exit 2) when the file is damaged, is not a fipp model, holds
arrays that would need pickle, or was trained on another feature set or version than the one asked.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numba
import numpy as np

from ..errors import BadInputError

#: the header's ``format`` field; ``FORMAT_VERSION`` changes when the arrays' meaning does
FORMAT = "fipp-detector-model"
FORMAT_VERSION = 1
KINDS = ("random_forest", "gradient_boosting")
_ARRAYS = ("left", "right", "feature", "threshold", "value", "roots")
#: the packaged default of each feature set (``fipp_cli/detect/models/``)
PACKAGED = {"laser-segment/2": "laser_legs.npz", "cloud-cluster/1": "cloud_people.npz"}
_MAX_NODES = 50_000_000


class ModelError(BadInputError):
    """A detector model file that cannot be used as asked (exit 2)."""


@dataclass(frozen=True)
class DetectorModel:
    """A binary tree-ensemble classifier over one feature set; ``predict`` gives scores in [0, 1]
    and a sample is positive when its score is at least ``threshold``."""

    kind: str
    feature_set: str
    features: tuple[str, ...]
    threshold: float
    left: np.ndarray  # (nodes,) int32: child index, -1 at a leaf
    right: np.ndarray  # (nodes,) int32
    feature: np.ndarray  # (nodes,) int32: column tested at a split
    split: np.ndarray  # (nodes,) float64: go left when x <= split
    value: np.ndarray  # (nodes,) float64: a leaf's probability (forest) or raw value (boosting)
    roots: np.ndarray  # (trees,) int64: each tree's root node
    base_score: float = 0.0  # boosting: raw score before the trees
    learning_rate: float = 1.0  # boosting: weight of each tree's value
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_arrays(self, "model")

    @cached_property
    def depth(self) -> int:
        """The longest root-to-leaf path (levels a prediction walks)."""
        return _depth(self.left, self.right, self.roots)

    @cached_property
    def digest(self) -> str:
        """sha256 of the arrays and the header (without provenance): two equal models share it."""
        h = hashlib.sha256()
        for a in (self.left, self.right, self.feature, self.split, self.value, self.roots):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(json.dumps(self._header(with_provenance=False), sort_keys=True).encode())
        return h.hexdigest()

    @property
    def name(self) -> str:
        """A short id naming the feature set, the kind and the content: ``laser-segment-rf-1a2b3c4d``."""
        short = {"random_forest": "rf", "gradient_boosting": "gb"}[self.kind]
        return f"{self.feature_set.split('/')[0]}-{short}-{self.digest[:8]}"

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Scores in [0, 1] of the rows of ``X`` (n, len(features)); NaN features go right."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != len(self.features):
            raise ValueError(f"model {self.name} wants (n, {len(self.features)}) features, got {X.shape}")
        if len(X) == 0:
            return np.zeros(0)
        # scikit-learn splits float32 features: compare the same values, so that a feature just above
        # a split goes the way it went in training
        return self._combine(self.value[self._leaves(X.astype(np.float32).astype(np.float64))])

    def _leaves(self, X: np.ndarray) -> np.ndarray:
        """The leaf each row of ``X`` reaches in each tree, (n, trees): a compiled walk (numba); for
        60 segments and the packaged 100 trees 0.35 ms a scan against 1.7 ms stepping all rows and
        trees level by level in numpy (``_leaves_numpy``; docs/detection.md)."""
        out: np.ndarray = _walk(np.ascontiguousarray(X, dtype=np.float64), self.left, self.right, self.feature,
                                self.split, self.roots)
        return out

    def _leaves_numpy(self, X: np.ndarray) -> np.ndarray:
        """The same walk in numpy, one step per tree level (the reference ``_walk`` is checked against)."""
        n, k = len(X), len(self.roots)
        node: np.ndarray = np.broadcast_to(self.roots, (n, k)).copy()
        rows = np.arange(n)[:, None]
        for _ in range(self.depth):
            inner = self.left[node] >= 0
            if not inner.any():
                break
            go_left = X[rows, self.feature[node]] <= self.split[node]
            node = np.where(inner, np.where(go_left, self.left[node], self.right[node]), node)
        return node

    def _combine(self, leaves: np.ndarray) -> np.ndarray:
        if self.kind == "random_forest":
            mean: np.ndarray = np.clip(leaves.mean(axis=1), 0.0, 1.0)
            return mean
        raw = self.base_score + self.learning_rate * leaves.sum(axis=1)
        out: np.ndarray = 1.0 / (1.0 + np.exp(-np.clip(raw, -500, 500)))
        return out

    def _header(self, with_provenance: bool = True) -> dict[str, Any]:
        doc: dict[str, Any] = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": self.kind,
                               "feature_set": self.feature_set, "features": list(self.features),
                               "threshold": self.threshold, "base_score": self.base_score,
                               "learning_rate": self.learning_rate}
        if with_provenance:
            doc["provenance"] = self.provenance
        return doc

    def save(self, path: str | Path) -> None:
        """Write the model as one ``.npz`` (temporary file in the same folder, then rename)."""
        path = Path(path)
        header = np.frombuffer(json.dumps(self._header(), sort_keys=True).encode(), dtype=np.uint8)
        buf = io.BytesIO()
        np.savez_compressed(buf, header=header, left=self.left, right=self.right, feature=self.feature,
                            threshold=self.split, value=self.value, roots=self.roots)
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        try:
            tmp.write_bytes(buf.getvalue())
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)

    def describe(self, file: str | None = None, threshold: float | None = None) -> dict[str, Any]:
        """What a session or report records of the model used; ``file``: where it was read from ("" is
        the packaged one; None leaves it out), ``threshold``: the one applied, when not the model's."""
        doc: dict[str, Any] = {"name": self.name, "kind": self.kind, "feature_set": self.feature_set,
                               "trees": int(len(self.roots)),
                               "threshold": self.threshold if threshold is None else threshold,
                               "sha256": self.digest}
        if file is not None:
            doc["file"] = file or "packaged"
        return doc


@numba.njit(cache=True, nogil=True)
def _walk(X: np.ndarray, left: np.ndarray, right: np.ndarray, feature: np.ndarray, split: np.ndarray,
          roots: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    out = np.empty((X.shape[0], roots.shape[0]), dtype=np.int64)
    for i in range(X.shape[0]):
        for j in range(roots.shape[0]):
            node = roots[j]
            while left[node] >= 0:  # children lie after their parent (checked on load): the walk ends
                node = left[node] if X[i, feature[node]] <= split[node] else right[node]
            out[i, j] = node
    return out


def _depth(left: np.ndarray, right: np.ndarray, roots: np.ndarray) -> int:
    level = np.asarray(roots, dtype=np.int64)
    d = 0
    while len(level):
        inner = level[left[level] >= 0]
        if not len(inner):
            break
        level = np.r_[left[inner], right[inner]]
        d += 1
    return d


def _check_arrays(m: DetectorModel, where: str) -> None:
    """The node arrays form trees: sizes agree, every child lies after its parent inside the arrays
    (no cycle, no walk out of bounds), split columns exist, leaf values are finite."""
    n = len(m.left)
    if m.kind not in KINDS:
        raise ModelError(f"{where}: kind {m.kind!r} is not one of {', '.join(KINDS)}")
    if not (len(m.right) == len(m.feature) == len(m.split) == len(m.value) == n) or n == 0 or n > _MAX_NODES:
        raise ModelError(f"{where}: node arrays of unequal or impossible lengths")
    if not len(m.roots) or m.roots.min() < 0 or m.roots.max() >= n:
        raise ModelError(f"{where}: tree roots outside the node arrays")
    idx = np.arange(n)
    inner = m.left >= 0
    if np.any((m.left < 0) != (m.right < 0)):
        raise ModelError(f"{where}: a node with one child")
    if np.any(inner & ((m.left <= idx) | (m.right <= idx) | (m.left >= n) | (m.right >= n))):
        raise ModelError(f"{where}: a child index that does not point forward inside the node arrays")
    if np.any(inner & ((m.feature < 0) | (m.feature >= len(m.features)))):
        raise ModelError(f"{where}: a split on a feature the model does not have")
    if not np.all(np.isfinite(m.value[~inner])) or not np.all(np.isfinite(m.split[inner])):
        raise ModelError(f"{where}: non-finite split or leaf values")
    if not (math.isfinite(m.threshold) and 0.0 <= m.threshold <= 1.0):
        raise ModelError(f"{where}: threshold {m.threshold} is not in [0, 1]")
    if not (math.isfinite(m.base_score) and math.isfinite(m.learning_rate)):
        raise ModelError(f"{where}: non-finite base score or learning rate")


def from_sklearn(estimator: Any, feature_set: str, features: Sequence[str], threshold: float,
                 provenance: dict[str, Any]) -> DetectorModel:
    """A fitted binary ``RandomForestClassifier`` or ``GradientBoostingClassifier`` as a model.

    Forest leaves hold the positive class's share of the leaf's training weight; boosting leaves
    their raw values, with the base score read back from the estimator's own decision function."""
    from sklearn.ensemble import GradientBoostingClassifier, RandomForestClassifier

    if list(getattr(estimator, "classes_", [])) != [0, 1] and list(getattr(estimator, "classes_", [])) != [False, True]:
        raise ValueError("want a binary classifier fitted on classes 0/1")
    if isinstance(estimator, RandomForestClassifier):
        trees = [e.tree_ for e in estimator.estimators_]
        kind, base, rate = "random_forest", 0.0, 1.0

        def leaf_values(t: Any) -> np.ndarray:
            v = np.asarray(t.value, dtype=np.float64)[:, 0, :]
            s = v.sum(axis=1)
            return np.where(s > 0, v[:, 1] / np.where(s > 0, s, 1.0), 0.0)
    elif isinstance(estimator, GradientBoostingClassifier):
        trees = [e.tree_ for e in np.asarray(estimator.estimators_)[:, 0]]
        kind, rate = "gradient_boosting", float(estimator.learning_rate)

        def leaf_values(t: Any) -> np.ndarray:
            return np.asarray(t.value, dtype=np.float64)[:, 0, 0]
        base = 0.0
    else:
        raise ValueError(f"not a supported estimator: {type(estimator).__name__}")
    lefts, rights, feats, splits, values, roots = [], [], [], [], [], []
    offset = 0
    for t in trees:
        left = np.asarray(t.children_left, dtype=np.int64)
        right = np.asarray(t.children_right, dtype=np.int64)
        lefts.append(np.where(left >= 0, left + offset, -1))
        rights.append(np.where(right >= 0, right + offset, -1))
        feats.append(np.where(left >= 0, np.asarray(t.feature, dtype=np.int64), 0))
        splits.append(np.where(left >= 0, np.asarray(t.threshold, dtype=np.float64), 0.0))
        values.append(leaf_values(t))
        roots.append(offset)
        offset += len(left)
    model = DetectorModel(kind, feature_set, tuple(features), float(threshold),
                          np.concatenate(lefts).astype(np.int32), np.concatenate(rights).astype(np.int32),
                          np.concatenate(feats).astype(np.int32), np.concatenate(splits),
                          np.concatenate(values), np.asarray(roots, dtype=np.int64), base, rate, dict(provenance))
    if kind == "gradient_boosting":  # base = the estimator's raw score minus the trees' part, at one point
        x0 = np.zeros((1, len(features)))
        raw0 = float(np.ravel(estimator.decision_function(x0))[0])
        trees_part = rate * float(model.value[model._leaves(x0)].sum())
        model = DetectorModel(kind, feature_set, tuple(features), float(threshold), model.left, model.right,
                              model.feature, model.split, model.value, model.roots, raw0 - trees_part, rate,
                              dict(provenance))
    return model


def load_model(path: str | Path, feature_set: str | None = None,
               features: Sequence[str] | None = None) -> DetectorModel:
    """A model read back from ``path``; ``feature_set`` / ``features``: the set (and names) the caller
    computes, refused when the model was trained on other ones."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("header", *_ARRAYS) if k not in z.files]
            if missing:
                raise ModelError(f"not a fipp detector model (no {', '.join(missing)} array)", path)
            arrays = {k: z[k] for k in ("header", *_ARRAYS)}
    except ModelError:
        raise
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise ModelError("holds object arrays that would need pickle to load; fipp never unpickles", path) \
                from None
        raise ModelError(f"damaged model file ({exc})"[:300], path) from None
    except (OSError, zipfile.BadZipFile, EOFError, KeyError) as exc:
        raise ModelError(f"damaged or unreadable model file ({type(exc).__name__}: {exc})"[:300], path) from None
    for k, a in arrays.items():
        if a.dtype.kind not in "iuf" or a.ndim != 1:
            raise ModelError(f"array {k!r} of dtype {a.dtype} and shape {a.shape}: not a fipp model", path)
    try:
        header = json.loads(arrays["header"].astype(np.uint8).tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ModelError("damaged model header (not JSON)", path) from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ModelError("not a fipp detector model (its header names no fipp format)", path)
    if header.get("format_version") != FORMAT_VERSION:
        raise ModelError(f"model format version {header.get('format_version')!r}; this fipp reads version "
                         f"{FORMAT_VERSION} (train it again with fipp train-detector)", path)
    try:
        model = DetectorModel(
            str(header["kind"]), str(header["feature_set"]), tuple(str(f) for f in header["features"]),
            float(header["threshold"]), arrays["left"].astype(np.int32), arrays["right"].astype(np.int32),
            arrays["feature"].astype(np.int32), arrays["threshold"].astype(np.float64),
            arrays["value"].astype(np.float64), arrays["roots"].astype(np.int64), float(header["base_score"]),
            float(header["learning_rate"]), dict(header.get("provenance") or {}))
    except ModelError as exc:
        raise ModelError(exc.message, path) from None
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(f"damaged model header ({type(exc).__name__}: {exc})"[:300], path) from None
    if feature_set is not None and model.feature_set != feature_set:
        raise ModelError(f"a model of feature set {model.feature_set!r}; this detector computes {feature_set!r} "
                         "(train one for it with fipp train-detector)", path)
    if features is not None and model.features != tuple(features):
        raise ModelError(f"a model of other features than this fipp computes for {model.feature_set} "
                         f"({len(model.features)} vs {len(features)}; train it again with fipp train-detector)", path)
    return model


def packaged_model_path(feature_set: str) -> Path:
    """Where the default model of ``feature_set`` ships inside the package."""
    if feature_set not in PACKAGED:
        raise ValueError(f"no packaged model for feature set {feature_set!r}")
    return Path(__file__).with_name("models") / PACKAGED[feature_set]


@lru_cache(maxsize=8)
def default_model(feature_set: str, features: tuple[str, ...] | None = None) -> DetectorModel:
    """The packaged default model of ``feature_set`` (read once per process)."""
    return load_model(packaged_model_path(feature_set), feature_set, features)


def resolve_model(path: str, feature_set: str, features: Sequence[str]) -> DetectorModel:
    """The model a detector of ``feature_set`` uses: the file at ``path`` when given (refused, naming
    both, when it is a model of another feature set: never silently replaced by the packaged one),
    else the packaged default."""
    if not path:
        return default_model(feature_set, tuple(features))
    model = load_model(path)
    if model.feature_set != feature_set:
        what = {"laser-segment/2": "2D laser scans", "cloud-cluster/1": "3D point clouds"}
        raise ModelError(f"a model of feature set {model.feature_set} ({what.get(model.feature_set, '?')}); the "
                         f"people here are detected in {what.get(feature_set, feature_set)} ({feature_set})", path)
    return load_model(path, feature_set, features)
