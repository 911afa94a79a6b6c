"""``fipp train-detector --positive BAG --negative BAG -o model.npz``: a leg classifier (``--kind scan``) or a
3D cluster classifier (``--kind clouds``) from your own recordings."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from .common import OptionTable, OutputPath, config_option, configure, echo_json, json_option, processing, progress_bar

#: option -> setting: training has no setting of its own; the segmenting it repeats is the
#: detector's (``detect.laser`` of --config), recorded in the model's provenance
SETTINGS: OptionTable = {}

CLASSIFIERS = ("random_forest", "gradient_boosting")


@click.command("train-detector")
@click.option("--positive", "positives", multiple=True, required=True, type=click.Path(), metavar="BAG",
              help="A recording with people labelled (repeatable). --kind scan: legs in a label topic inside it "
                   "(leg_tracker's *_extracted.bag) or a CSV given with --labels. --kind clouds: people in its "
                   "ground-truth track topic (fipp simulate's /fipp/ground_truth; --truth-topic) or a CSV given "
                   "with --truth.")
@click.option("--labels", "labels", multiple=True, metavar="TOPIC|FILE.csv",
              help="The labels of the positive recordings: a geometry_msgs/PoseArray topic of leg positions "
                   "inside each (default: its only PoseArray topic), or a CSV t,x,y (s on the recording's clock, "
                   "m in the laser's frame) per --positive, repeated in their order.")
@click.option("--scan-topic", default=None, metavar="TOPIC",
              help="The LaserScan topic of the positive recordings the labels are of (default: their only one, "
                   "e.g. /training_scan). Negative recordings give every LaserScan topic they have.")
@click.option("--negative", "negatives", multiple=True, type=click.Path(), metavar="BAG",
              help="A recording with nobody in it (repeatable): every segment of every scan is not a leg, every "
                   "cluster of every cloud is clutter. Required for --kind scan; optional for --kind clouds (the "
                   "clusters far from every true person of the positive recordings are clutter too).")
@click.option("--truth", "truths", multiple=True, metavar="FILE.csv",
              help="--kind clouds: the people of the positive recordings as a CSV t,id,x,y (s on the recording's "
                   "clock, m in the fixed frame ingest uses: --fixed-frame of the config, else the root of the "
                   "cloud's tf tree), one per --positive in their order (default: each recording's ground-truth "
                   "track topic).")
@click.option("--truth-topic", default=None, metavar="TOPIC",
              help="--kind clouds: the ground-truth track topic of the positive recordings (default: the one named "
                   "*ground_truth*, e.g. /fipp/ground_truth).")
@click.option("--cloud-topic", default=None, metavar="TOPIC",
              help="--kind clouds: the sensor_msgs/PointCloud2 topic to read (default: as ingest chooses, the one "
                   "with most messages).")
@click.option("-o", "--output", "out", type=OutputPath("file"), required=True,
              help="Model file to write (.npz; replaced atomically, never half-written).")
@click.option("--kind", type=click.Choice(["scan", "clouds"]), default="scan", show_default=True,
              help="What the model classifies: segments of 2D laser scans (scan), or clusters of 3D point clouds "
                   "(clouds; used by 'fipp ingest --tracker clouds --detector-model').")
@click.option("--classifier", type=click.Choice(CLASSIFIERS), default="random_forest", show_default=True,
              help="The scikit-learn ensemble to fit.")
@click.option("--threshold", type=float, default=None, metavar="X",
              help="Decision threshold in [0, 1] (default: the cross-validated score that keeps 80 % of the "
                   "labelled legs, train.RECALL_TARGET; --kind clouds: 98.5 % of the people, "
                   "train_clouds.CLOUD_RECALL_TARGET).")
@click.option("--folds", type=int, default=5, show_default=True, metavar="N",
              help="Cross-validation folds (over 5 s blocks of each recording, never splitting a block).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the folds and the classifier.")
@config_option
@json_option
def command(positives: tuple[str, ...], labels: tuple[str, ...], scan_topic: str | None,
            negatives: tuple[str, ...], truths: tuple[str, ...], truth_topic: str | None, cloud_topic: str | None,
            out: str, kind: str, classifier: str, threshold: float | None, folds: int,
            seed: int, config_path: str | None, as_json: bool) -> None:
    """Train a leg classifier for 2D laser scans (or, --kind clouds, a person classifier for
    the clusters of 3D point clouds) from labelled recordings and write it to OUT.

    Every scan of a positive recording that has labels is split into segments as the
    detector splits it; the segment nearest each labelled leg (within 0.15 m) is a leg,
    segments farther than 0.5 m from every label are not, the ones between are left out.
    Every segment of a negative recording is not a leg. Each labelled leg is also learned
    as seen 0.5-8 m farther away (resampled at the scanner's beam spacing), so that the
    model knows legs beyond those labelled. Prints the cross-validated
    precision, recall, F1 and average precision (folds over 5 s blocks, so that nearly equal
    neighbouring scans are never on both sides), then fits on everything and writes the
    model (trees as plain arrays, loaded without pickle) with its provenance.
    `fipp ingest --detector-model OUT` uses it (docs/detection.md, "Training your own detector").

    --kind clouds: each recording's PointCloud2 topic is placed in the fixed frame through
    its tf as ingest places it, and clustered as the detector clusters it (after the static
    background, and once more without it); a cluster within 0.4 m of a true person at its
    scan's stamp is a person, one farther than 1 m from all of them clutter, every cluster
    of a --negative recording clutter. The threshold keeps 98.5 % of the people out of fold.

    \b
    Example (leg_tracker's bags: labels in /leg_cluster_positions, scans in /training_scan):
      fipp train-detector --positive ../shared/data/laser/positive_2_extracted.bag \\
          --positive ../shared/data/laser/positive_4_extracted.bag \\
          --negative ../shared/data/laser/negative_2.bag -o my_legs.npz
      fipp ingest positive_6.bag --detector-model my_legs.npz -o s6

    \b
    Example (3D: fipp simulate's recordings, truth in /fipp/ground_truth):
      fipp train-detector --kind clouds --positive crowd.mcap --negative empty.mcap -o my_people.npz
      fipp ingest other.mcap --tracker clouds --detector-model my_people.npz -o s
    """
    from ..detect import train
    from ..detect.laser_features import FEATURE_SET, FEATURES
    from ..errors import UsageError

    cfg = configure(config_path, SETTINGS, locals())
    _check_kind_options(kind, labels, scan_topic, negatives, truths, truth_topic, cloud_topic)
    if threshold is not None and not (math.isfinite(threshold) and 0.0 <= threshold <= 1.0):
        raise UsageError(f"--threshold {threshold:g}: must be in [0, 1]")
    if folds < 2:
        raise UsageError(f"--folds {folds}: cross-validation needs at least 2 folds")
    both = sorted({str(Path(p).resolve()) for p in positives} & {str(Path(p).resolve()) for p in negatives})
    if both:
        raise UsageError(f"{both[0]}: given both as --positive and as --negative")
    if kind == "clouds":
        _train_clouds(positives, negatives, truths, truth_topic, cloud_topic, out, classifier, threshold, folds, seed,
                      cfg, as_json)
        return
    specs = _label_specs(positives, labels)
    samples = train.Samples.empty(FEATURE_SET, FEATURES)
    jobs = [(p, s) for p, s in zip(positives, specs, strict=True)] + [(n, None) for n in negatives]
    with progress_bar("reading recordings", enabled=not as_json) as bar:
        for i, (path, spec) in enumerate(jobs):
            processing(path)
            _add_recording(samples, path, spec, i < len(positives), scan_topic, cfg)
            bar(i + 1, len(jobs))
    processing(None)
    settings = {**train.laser_settings(cfg.detect), "scan_topic": scan_topic, "folds": folds, "seed": seed}
    _fit_and_write(train.fit, "scan", samples, classifier, threshold, folds, seed, settings, out, as_json)


def _check_kind_options(kind: str, labels: tuple[str, ...], scan_topic: str | None, negatives: tuple[str, ...],
                        truths: tuple[str, ...], truth_topic: str | None, cloud_topic: str | None) -> None:
    """Refuse options of the other --kind, and --kind scan without --negative."""
    from ..errors import UsageError

    if kind == "scan":
        given = [n for n, v in (("--truth", truths), ("--truth-topic", truth_topic), ("--cloud-topic", cloud_topic))
                 if v]
        if given:
            raise UsageError(f"{given[0]} is for --kind clouds (--kind scan takes --labels and --scan-topic)")
        if not negatives:
            raise UsageError("Missing option '--negative': --kind scan needs a recording with nobody in it")
        return
    given = [n for n, v in (("--labels", labels), ("--scan-topic", scan_topic)) if v]
    if given:
        raise UsageError(f"{given[0]} is for --kind scan (--kind clouds takes --truth, --truth-topic and "
                         "--cloud-topic)")
    if truths and truth_topic:
        raise UsageError("--truth and --truth-topic: give the people either as CSV files or as a topic")


def _train_clouds(positives: tuple[str, ...], negatives: tuple[str, ...], truths: tuple[str, ...],
                  truth_topic: str | None, cloud_topic: str | None, out: str, classifier: str,
                  threshold: float | None, folds: int, seed: int, cfg: Any, as_json: bool) -> None:
    """--kind clouds: samples from every recording, cross-validation, the model written, the summary."""
    from ..detect import train
    from ..detect.cloud_features import FEATURE_SET, FEATURES
    from ..detect.train_clouds import cloud_recording_samples, cloud_settings, fit_clouds
    from ..errors import UsageError

    if truths and len(truths) != len(positives):
        raise UsageError(f"--truth given {len(truths)} times for {len(positives)} --positive recordings: give one "
                         "CSV per --positive, in their order")
    specs: list[str | None] = list(truths) if truths else [None] * len(positives)
    samples = train.Samples.empty(FEATURE_SET, FEATURES)
    jobs = [(p, s, False) for p, s in zip(positives, specs, strict=True)] + [(n, None, True) for n in negatives]
    with progress_bar("reading recordings", enabled=not as_json) as bar:
        for i, (path, spec, negative) in enumerate(jobs):
            processing(path)
            cloud_recording_samples(samples, path, truth=spec, truth_topic=truth_topic, cloud_topic=cloud_topic,
                                    negative=negative, cfg=cfg)
            bar(i + 1, len(jobs))
    processing(None)
    settings = {**cloud_settings(cfg), "cloud_topic": cloud_topic, "truth_topic": truth_topic, "folds": folds,
                "seed": seed}
    _fit_and_write(fit_clouds, "clouds", samples, classifier, threshold, folds, seed, settings, out, as_json)


def _fit_and_write(fit: Any, kind: str, samples: Any, classifier: str, threshold: float | None, folds: int,
                   seed: int, settings: dict[str, Any], out: str, as_json: bool) -> None:
    """Cross-validate and fit (``fit``: ``train.fit`` or ``train_clouds.fit_clouds``), write the model
    atomically, print what was measured."""
    from ..detect import train

    with progress_bar("cross-validating", enabled=not as_json) as bar:
        model, cv = fit(samples, classifier, threshold=threshold, folds=folds, seed=seed, settings=settings,
                        progress=lambda done: bar(done, folds))
    Path(out).absolute().parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    summary = {"output": str(out), "kind": kind, "model": model.describe(), "feature_set": model.feature_set,
               "classifier": classifier, "cross_validation": cv.to_dict(), "block_s": train.BLOCK_S,
               "recordings": samples.sources}
    if as_json:
        echo_json(summary)
        return
    for line in _lines(summary):
        click.echo(line)


def _is_csv(spec: str) -> bool:
    """A --labels value naming a file (a CSV) rather than a topic."""
    return spec.lower().endswith(".csv") or Path(spec).is_file()


def _label_specs(positives: tuple[str, ...], labels: tuple[str, ...]) -> list[str | None]:
    """Each positive recording's labels: None (its only PoseArray topic), a topic, or a CSV path."""
    from ..errors import UsageError

    if not labels:
        return [None] * len(positives)
    if len(labels) == 1 and not _is_csv(labels[0]):
        return [labels[0]] * len(positives)
    if len(labels) != len(positives):
        raise UsageError(f"--labels given {len(labels)} times for {len(positives)} --positive recordings: give one "
                         "label topic for all of them, or one topic or CSV per --positive, in their order")
    return list(labels)


def _add_recording(samples: Any, path: str, spec: str | None, positive: bool, scan_topic: str | None,
                   cfg: Any) -> None:
    """Add one recording's segments, refusing (naming it) a recording that gives none of its kind."""
    from ..detect import train
    from ..detect.labels import labels_from_csv, read_label_topic
    from ..errors import BadInputError

    before = len(samples.sources)
    if not positive:
        train.recording_samples(samples, path, cfg=cfg.detect.laser)
        got = sum(s["negatives"] for s in samples.sources[before:])
        if got == 0:
            raise BadInputError("a negative recording whose scans hold no segment to learn from", path)
        return
    if spec is not None and _is_csv(spec):
        leg_labels = labels_from_csv(spec)
    else:
        leg_labels = read_label_topic(path, spec, scan_topic)
    train.recording_samples(samples, path, labels=leg_labels, scan_topic=scan_topic, cfg=cfg.detect.laser)
    src = samples.sources[-1]
    if src["positives"] == 0:
        where = f"{leg_labels.topic}" if leg_labels.topic else spec
        raise BadInputError(f"none of the {len(leg_labels.legs)} labelled legs of {where} lies within "
                            f"{train.POS_M:g} m of a segment of its {src['labelled_scans']} labelled scans (labels "
                            "of another scan topic, or not in the laser's frame?)", path)


def _lines(s: dict[str, Any]) -> list[str]:
    """The text the command prints."""
    cv, m = s["cross_validation"], s["model"]
    pos, neg = cv["positives"], cv["negatives"]
    person, other, scans = ("people", "clutter clusters", "clouds") if s["kind"] == "clouds" else \
        ("legs", "other segments", "scans")
    out = [f"model      {s['output']}  ({m['name']}: {s['classifier']}, {m['trees']} trees, "
           f"feature set {s['feature_set']})",
           f"samples    {pos} {person}, {neg} {other} from {len(s['recordings'])} recording topics"]
    for r in s["recordings"]:
        extra = f", {r['labelled_scans']} labelled {scans}" if r["kind"] == "positive" else ""
        out.append(f"  {r['kind']:<9}{r['path']} {r['topic']}: {r['positives']} {person}, {r['negatives']} "
                   f"{other.split()[0]}{extra}")
    out.append(f"cross-validated over {cv['folds']} folds of {s['block_s']:g} s blocks, at threshold "
               f"{cv['threshold']:.3f}:")
    out.append(f"  precision {cv['precision']:.3f}  recall {cv['recall']:.3f}  F1 {cv['f1']:.3f}  "
               f"average precision {cv['average_precision']:.3f}")
    return out
