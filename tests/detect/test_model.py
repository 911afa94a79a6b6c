"""The detector model format: scikit-learn ensembles as arrays that predict as sklearn does, saved
atomically, and every damaged, foreign, pickled or inconsistent file refused with ModelError."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sklearn.ensemble import GradientBoostingClassifier, RandomForestClassifier

from fipp_cli.detect.model import FORMAT_VERSION, DetectorModel, ModelError, from_sklearn, load_model, resolve_model
from fipp_cli.errors import BadInputError

#: predictions are the same sums and means over the same leaves as sklearn's: only rounding differs
PROBA_ATOL = 1e-12
FEATURES = ("a", "b", "c", "d", "e")
LASER = "laser-segment/2"
CLOUD = "cloud-cluster/1"


def data(n: int = 600, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two overlapping classes (so that leaves hold mixed shares); values exact in float32, as
    sklearn's trees compare float32 features (a float64 right at a split could go either way)."""
    rng = np.random.default_rng(seed)
    y = (rng.random(n) < 0.4).astype(np.int64)
    X = rng.normal(0.0, 1.0, (n, len(FEATURES))) + 1.2 * y[:, None] * np.array([1.0, -1.0, 0.5, 0.0, 0.0])
    return X.astype(np.float32).astype(np.float64), y


def fitted(kind: str, seed: int = 0) -> tuple[Any, np.ndarray, np.ndarray]:
    X, y = data(seed=seed)
    if kind == "random_forest":
        est = RandomForestClassifier(n_estimators=25, max_depth=8, min_samples_leaf=2, random_state=seed)
    else:
        est = GradientBoostingClassifier(n_estimators=40, max_depth=3, learning_rate=0.2, subsample=0.8,
                                         random_state=seed)
    return est.fit(X, y), X, y


def model(kind: str = "random_forest", feature_set: str = LASER) -> DetectorModel:
    est, _, _ = fitted(kind)
    return from_sklearn(est, feature_set, FEATURES, 0.5, {"data": "synthetic"})


@pytest.mark.parametrize("kind", ["random_forest", "gradient_boosting"])
def test_a_saved_model_predicts_as_sklearn(kind: str, tmp_path: Path) -> None:
    est, X, _ = fitted(kind)
    m = from_sklearn(est, LASER, FEATURES, 0.42, {"data": "synthetic", "n": 600})
    path = tmp_path / "m.npz"
    m.save(path)
    back = load_model(path, LASER, FEATURES)
    Xt, _ = data(400, seed=7)  # unseen rows too
    for rows in (X, Xt):
        np.testing.assert_allclose(back.predict(rows), est.predict_proba(rows)[:, 1], rtol=0, atol=PROBA_ATOL)
    assert back.kind == kind and back.threshold == 0.42 and back.features == FEATURES
    assert back.provenance == {"data": "synthetic", "n": 600}
    assert back.digest == m.digest and back.name == m.name and back.name.startswith("laser-segment-")
    assert back.describe()["trees"] == len(est.estimators_)
    assert back.predict(np.zeros((0, len(FEATURES)))).shape == (0,)
    with pytest.raises(ValueError, match="wants"):
        back.predict(np.zeros((3, 2)))


def test_save_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "m.npz"
    first = model("random_forest")
    first.save(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]  # no temporary file left
    before = path.read_bytes()

    def fail(src: Any, dst: Any) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        model("gradient_boosting").save(path)
    assert path.read_bytes() == before  # the old model is whole ...
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]  # ... and the half-written one gone
    monkeypatch.undo()
    model("gradient_boosting").save(path)
    assert load_model(path).kind == "gradient_boosting"


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def rewrite(path: Path, header: dict[str, Any] | None = None, **arrays: np.ndarray) -> None:
    """Write ``path`` again with header fields and arrays replaced."""
    a = arrays_of(path)
    if header is not None:
        doc = json.loads(a["header"].tobytes().decode())
        doc.update(header)
        a["header"] = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)
    a.update(arrays)
    np.savez(path, **a)  # type: ignore[arg-type]


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    path = tmp_path / "m.npz"
    model().save(path)
    return path


def refused(path: Path, match: str, **kw: Any) -> ModelError:
    with pytest.raises(ModelError, match=match) as err:
        load_model(path, **kw)
    assert isinstance(err.value, BadInputError) and err.value.exit_code == 2
    assert err.value.path == str(path)
    assert "\n" not in str(err.value)
    return err.value


def test_damaged_files_are_refused(saved: Path, tmp_path: Path) -> None:
    whole = saved.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(whole[: len(whole) // 2])
    refused(cut, "damaged")
    noise = tmp_path / "noise.npz"
    noise.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    refused(noise, "damaged|not a fipp")
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    refused(empty, "damaged|not a fipp")
    refused(tmp_path / "absent.npz", "damaged or unreadable")
    bare = tmp_path / "bare.npz"  # a zip of arrays without the header
    np.savez(bare, **{k: v for k, v in arrays_of(saved).items() if k != "header"})
    refused(bare, "no header array")
    other = tmp_path / "other.npz"  # a zip that is no npz at all
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("README.txt", "hello")
    refused(other, "not a fipp detector model")
    bad_json = tmp_path / "json.npz"
    a = arrays_of(saved)
    a["header"] = np.frombuffer(b"{not json", dtype=np.uint8)
    np.savez(bad_json, **a)  # type: ignore[arg-type]
    refused(bad_json, "not JSON")


def test_an_object_array_is_refused_saying_pickle(saved: Path) -> None:
    a: dict[str, Any] = arrays_of(saved)
    a["value"] = np.array([{"__reduce__": "os.system"}] * len(a["value"]), dtype=object)
    buf = io.BytesIO()
    np.savez(buf, **a)  # numpy pickles object arrays when saving
    saved.write_bytes(buf.getvalue())
    err = refused(saved, "pickle")
    assert "never unpickles" in err.message


def test_another_format_version_or_format_is_refused(saved: Path) -> None:
    rewrite(saved, {"format_version": FORMAT_VERSION + 1})
    refused(saved, f"format version {FORMAT_VERSION + 1}; this fipp reads version {FORMAT_VERSION}")
    rewrite(saved, {"format_version": FORMAT_VERSION, "format": "something-else"})
    refused(saved, "names no fipp format")


def test_another_feature_set_or_other_features_are_refused(saved: Path) -> None:
    assert load_model(saved, LASER, FEATURES).feature_set == LASER
    refused(saved, "feature set 'laser-segment/2'; this detector computes 'cloud-cluster/1'", feature_set=CLOUD)
    refused(saved, "other features", feature_set=LASER, features=(*FEATURES, "f"))


def test_inconsistent_node_arrays_are_refused(saved: Path) -> None:
    a = arrays_of(saved)
    left, right = a["left"].copy(), a["right"].copy()
    inner = np.flatnonzero(left >= 0)
    i = int(inner[inner > 0][0])
    left[i] = i - 1  # a child pointing backwards: a cycle or a walk into another tree
    rewrite(saved, left=left)
    refused(saved, "does not point forward")
    right2 = right.copy()
    right2[int(inner[0])] = len(right) + 5  # a child outside the arrays
    rewrite(saved, left=a["left"], right=right2)
    refused(saved, "does not point forward")
    feature = a["feature"].copy()
    feature[int(inner[0])] = len(FEATURES)  # a split on a column the model does not have
    rewrite(saved, right=a["right"], feature=feature)
    refused(saved, "feature the model does not have")
    rewrite(saved, feature=a["feature"], roots=np.array([len(left)], dtype=np.int64))
    refused(saved, "roots outside")
    rewrite(saved, roots=a["roots"], value=a["value"][:-1])
    refused(saved, "unequal")
    rewrite(saved, {"threshold": 1.5}, value=a["value"])
    refused(saved, r"threshold 1.5 is not in \[0, 1\]")
    rewrite(saved, {"threshold": 0.5, "kind": "svm"})
    refused(saved, "kind 'svm'")
    rewrite(saved, {"kind": "random_forest"}, left=np.array(["x"] * len(a["left"])))
    refused(saved, "dtype")


def test_resolve_model_refuses_a_model_of_the_other_feature_set(tmp_path: Path) -> None:
    cloud = tmp_path / "cloud.npz"
    model(feature_set=CLOUD).save(cloud)
    with pytest.raises(ModelError) as err:
        resolve_model(str(cloud), LASER, FEATURES)
    assert "cloud-cluster/1 (3D point clouds)" in err.value.message and "2D laser scans" in err.value.message
    assert err.value.path == str(cloud)
    laser = tmp_path / "laser.npz"
    model(feature_set=LASER).save(laser)
    assert resolve_model(str(laser), LASER, FEATURES).feature_set == LASER
    with pytest.raises(ModelError, match="other features"):
        resolve_model(str(laser), LASER, (*FEATURES, "extra"))
