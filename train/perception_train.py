"""``fjoin train perception``: generate (or load) the datasets, train, save, and print Tables I-IV.

Steps, all seeded (same seed, same datasets, same models, same figures):

1. datasets (:mod:`train.datasets`): formation/angle, group/outlier and their shifted twins,
   and the pose set, cached under ``--data`` and regenerated on demand;
2. orientation and ground: :class:`perception.features.OrientationRegressor` (a person's
   view-relative body yaw from their keypoints) and :class:`perception.features.GroundRegressor`
   (where they stand) fitted on the training splits' people and the pose set's, and their
   simulated ground truth;
   the geometric encodings and the CRF's geometric features use both;
3. CRF (Table I): feature set (paper / geometric) and c1 chosen by 3-fold CV on the group
   set's training split, then fitted on all of it, each frame also mirrored;
4. SVMs (Tables II-IV): the formation classifier is tuned (C, gamma by GridSearchCV) for each
   encoding (:data:`ENCODINGS`: the paper's, trained as the paper did, and geometric with the
   group's view, trained also on each group's mirror image, its label mirrored by
   :func:`perception.classifiers.mirror_label`, a group and its twin always in the same fold)
   on the training split; the one with the best CV score is kept, and the angle and joint
   classifiers use it, trained the same way. The angle classifier gets the formation as an
   extra feature (true formations to train, the formation classifier's predictions to test)
   and only the group's members;
5. the rule-based baseline (its two thresholds tuned on the training split) on the same test
   split;
6. everything again on the shifted sets, which no step above ever saw;
7. models to ``--models`` (default: the package's ``perception/models``), confusion matrices
   (PNG) and ``report.json`` to ``--out``.

Protocols, as in the paper: Table I is per person (precision, recall, F1 of G and O; "avg" is
their mean); Table II is weighted F1 on the views Pathi et al. tested (face-to-face -90/90,
side-by-side -90, L-shaped -90, triangle -90/90), reported also on all views; Table III is
weighted F1 of the angle bins; Table IV is per-(formation, angle) accuracy of the joint
classifier against the rules' formation accuracy (the rules predict no angle).

JSON (``--json``): one object with ``group_outlier_f1``, ``formation_f1`` (all test views),
``angle_f1``, ``joint_accuracy``, ``rule_formation_f1`` (Pathi views, the paper's protocol),
``rule_joint_accuracy`` and the other figures below, and ``"shifted"`` with the same keys.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from fjoin_env.formations import PAPER_FORMATIONS, VIEW_BINS_DEG

PAPER: dict[str, Any] = {
    "group_precision": 0.92,
    "group_recall": 0.92,
    "group_f1": 0.92,
    "outlier_precision": 0.89,
    "outlier_recall": 0.89,
    "outlier_f1": 0.89,
    "group_outlier_f1": 0.91,
    "formation_f1_per_class": {
        "face-to-face": 0.99, "side-by-side": 0.97, "L-shaped": 0.98, "triangle": 1.00,
    },
    "rule_formation_f1_per_class": {
        "face-to-face": 0.68, "side-by-side": 0.94, "L-shaped": 0.49, "triangle": 0.63,
    },
    "formation_f1": 0.98,
    "rule_formation_f1": 0.69,
    "angle_f1_per_bin": {-90: 0.95, -60: 0.96, -30: 0.98, 0: 0.97, 30: 0.93, 60: 0.94, 90: 0.96},
    "angle_f1": 0.96,
    "joint_accuracy": 0.92,
    "rule_joint_accuracy": 0.37,
    # Table IV: (ours, rule-based) per formation and angle.
    "table4": {
        "face-to-face": {-90: (0.80, 0.54), -60: (0.86, 0.43), -30: (0.96, 0.45), 0: (1.00, 0.00),
                         30: (0.98, 0.22), 60: (0.95, 0.03), 90: (0.70, 0.82)},
        "side-by-side": {-90: (0.91, 0.94), -60: (0.82, 0.96), -30: (0.88, 0.86), 0: (0.96, 0.00),
                         30: (0.83, 0.21), 60: (0.88, 0.02), 90: (0.97, 0.02)},
        "L-shaped": {-90: (0.99, 0.49), -60: (0.98, 0.29), -30: (0.82, 0.06), 0: (0.90, 0.25),
                     30: (0.81, 0.10), 60: (0.93, 0.30), 90: (0.83, 0.01)},
        "triangle": {-90: (0.97, 0.48), -60: (1.00, 0.56), -30: (0.90, 0.00), 0: (1.00, 0.56),
                     30: (1.00, 0.00), 60: (0.99, 0.91), 90: (0.97, 0.78)},
    },
}  # fmt: skip
# Views on which Pathi et al.'s system was tested (the paper's Table II protocol).
PATHI_VIEWS: dict[str, tuple[int, ...]] = {
    "face-to-face": (-90, 90),
    "side-by-side": (-90,),
    "L-shaped": (-90,),
    "triangle": (-90, 90),
}
HEADLINE_KEYS = (
    "group_outlier_f1",
    "formation_f1",
    "angle_f1",
    "joint_accuracy",
    "rule_formation_f1",
    "rule_joint_accuracy",
)
MODEL_NAMES = ("orientation", "crf", "formation", "angle", "joint")
CRF_GRID: dict[str, list[Any]] = {
    "feature_set": ["paper", "geometric"],
    "c1": [0.05, 0.5],
    "c2": [0.01],
}
# Encodings compared, and whether each trains on mirror images too. (The plain geometric
# encoding, "geometric_view" without the view cues, scored 0.874 in 3-fold CV of the joint
# classifier on the 4,704-frame set against 0.893 with them, so it is no longer searched.)
# "geometric_ring" (perception.features) adds the ring cues (hidden members, open side) to
# "geometric_view". It is not searched: chosen by CV on the training split (formation 0.9666
# -> 0.9702, angle 0.9528 -> 0.9562, joint 0.9284 -> 0.9330), it moved the held-out figures
# little (formation 0.9643 -> 0.9650, angle 0.9436 -> 0.9429, joint 0.9238 -> 0.9320; all
# measured on the datasets from before plants were kept off the members' lines of sight) and
# cost 21 us per classified group (its cues and 16 more SVM features), which the Perceiver's
# 1 ms budget cannot spare. Pass it to PoseFeatures to use it.
ENCODINGS = ("paper", "geometric_view")
MIRRORED = {"paper": False, "geometric_view": True, "geometric_ring": True}
# The SVMs' search: C, and gamma in multiples of 1 / n_features (scikit-learn's "scale"); the
# optimum of wider searches on the training split (C 3-300, gamma 0.5-2) lay inside it.
SVM_GRID: dict[str, tuple[float, ...]] = {"C_grid": (10.0, 30.0), "gamma_grid": (0.5, 1.0)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from train.datasets import default_data_dir

    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "--out", type=Path, default=default_data_dir() / "report", help="report.json and PNGs"
    )
    parser.add_argument(
        "--models", type=Path, default=None, help="where models go (default perception/models)"
    )
    parser.add_argument("--data", type=Path, default=default_data_dir(), help="dataset cache")
    parser.add_argument(
        "--n-frames", type=int, default=None, help="formation-set frames (others scale; 14112)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    parser.add_argument("--regenerate", action="store_true", help="regenerate cached datasets")
    parser.add_argument("--no-save", action="store_true", help="do not write model files")


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import matplotlib

    matplotlib.use("Agg")
    from train import datasets as D

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    counts = D.frame_counts(args.n_frames)
    data = {
        kind: D.load_or_generate(
            args.data, kind, counts[kind], args.seed, args.workers, args.regenerate, progress=True
        )
        for kind in D.KINDS
    }
    timings["datasets_s"] = time.perf_counter() - t0
    jobs = args.workers if args.workers is not None else (os.cpu_count() or 1)
    report = train_and_evaluate(data, seed=args.seed, n_jobs=jobs, timings=timings)
    models = report.pop("_models")
    models_dir = args.models if args.models is not None else _package_models_dir()
    if not args.no_save:
        report["model_files"] = save_models(models, models_dir, report)
    args.out.mkdir(parents=True, exist_ok=True)
    report["figures"] = write_confusion_matrices(report.pop("_confusions"), args.out)
    timings["total_s"] = time.perf_counter() - t0
    report["timings"] = {k: round(v, 2) for k, v in timings.items()}
    (args.out / "report.json").write_text(json.dumps(_jsonable(report), indent=2, sort_keys=True))
    if args.json:
        print(json.dumps(_jsonable(report), sort_keys=True))
    else:
        print(format_tables(report))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="fjoin train perception", description=__doc__.split("\n")[0]
    )
    add_arguments(parser)
    return run(parser.parse_args(argv))


def _package_models_dir() -> Path:
    import perception

    return Path(perception.__file__).parent / "models"


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ training
def train_and_evaluate(
    data: dict[str, Any], seed: int = 0, n_jobs: int = 1, timings: dict[str, float] | None = None
) -> dict[str, Any]:
    """Train every model on the training splits and evaluate on the test and shifted sets."""
    from sklearn.frozen import FrozenEstimator
    from sklearn.model_selection import GridSearchCV, KFold

    from perception.classifiers import (
        angle_classifier,
        formation_classifier,
        joint_classifier,
        joint_label,
    )
    from perception.crf import GroupOutlierCRF
    from perception.features import (
        GroundRegressor,
        OrientationRegressor,
        PoseFeatures,
        estimate_ground,
        view_relative_yaw,
        with_formations,
    )
    from perception.rules import RuleBasedFormation

    timings = timings if timings is not None else {}
    report: dict[str, Any] = {"datasets": {k: d.summary() for k, d in data.items()}}

    # -- orientation (the geometric encodings' body yaw), on the training splits' people ------
    t = time.perf_counter()
    truths = [
        data["formation"].pose_truth(data["formation"].indices("train")),
        data["group"].pose_truth(data["group"].indices("train"), members_only=False),
    ]
    if "pose" in data:  # people drawn for the yaw network alone (train.datasets, ``pose``)
        truths.append(data["pose"].pose_truth(data["pose"].indices(None), members_only=False))
    poses = np.concatenate([tr["keypoints"] for tr in truths])
    yaws = np.concatenate([view_relative_yaw(tr["body_yaw"], tr["ground_xy"]) for tr in truths])
    grounds = np.concatenate([tr["ground_xy"] for tr in truths])
    _log(f"orientation and ground regressors on {len(poses)} training poses")
    # The pose set gives the network 2.7 times the people. Wider ones gain a little from them
    # (the training split's cross-validation for 64-32 / 128-64 / 256-128: formation 0.9818 /
    # 0.9824 / 0.9847, joint 0.9499 / 0.9518 / 0.9542) but cost the Perceiver 26 / 95 us more
    # per frame of five people (each pose and its twin) within its 1 ms: the default stays.
    orientation_reg = OrientationRegressor(random_state=seed).fit(poses, yaws)
    orientation = FrozenEstimator(orientation_reg)
    # The learned ground positions replace the ground plane only where they are better: on a
    # fifth of the training poses held out from the regressor's fit.
    image_size = data["formation"].image_size
    held = np.random.default_rng(seed).random(len(poses)) < 0.2
    ground_reg = GroundRegressor(image_size=image_size, random_state=seed).fit(
        poses[~held], grounds[~held]
    )
    learned_m = float(np.nanmedian(np.hypot(*(ground_reg.predict(poses[held]) - grounds[held]).T)))
    plane_m = float(
        np.nanmedian(np.hypot(*(estimate_ground(poses[held], image_size) - grounds[held]).T))
    )
    ground = FrozenEstimator(ground_reg) if learned_m < plane_m else None
    report["orientation"] = {
        "training_poses": int(len(poses)),
        "ground": {
            "validation_error_m_median": {"learned": learned_m, "plane": plane_m},
            "chosen": "learned" if ground is not None else "plane",
        },
    }
    for name, kind in (("test", "formation"), ("shifted", "formation_shifted")):
        d = data[kind]
        tr = d.pose_truth(d.indices("test" if name == "test" else None))
        miss = orientation_reg.predict(tr["keypoints"]) - view_relative_yaw(
            tr["body_yaw"], tr["ground_xy"]
        )
        err = np.degrees(np.abs(np.angle(np.exp(1j * miss))))
        plane = np.hypot(*(estimate_ground(tr["keypoints"], d.image_size) - tr["ground_xy"]).T)
        learned = np.hypot(*(ground_reg.predict(tr["keypoints"]) - tr["ground_xy"]).T)
        report["orientation"][name] = {
            "yaw_error_deg_median": float(np.median(err)),
            "yaw_error_deg_p90": float(np.percentile(err, 90)),
            "ground_error_m_median": float(np.nanmedian(learned)),
            "ground_error_m_p90": float(np.nanpercentile(learned, 90)),
            "plane_ground_error_m_median": float(np.nanmedian(plane)),
            "plane_ground_error_m_p90": float(np.nanpercentile(plane, 90)),
        }
    timings["orientation_s"] = time.perf_counter() - t

    # -- CRF ---------------------------------------------------------------------------------
    t = time.perf_counter()
    group = data["group"]
    X_seq, y_seq = group.sequences(group.indices("train"))
    _log(f"CRF: searching {CRF_GRID} on {len(X_seq)} training frames")
    search = GridSearchCV(
        GroupOutlierCRF(
            image_size=group.image_size, orientation=orientation, ground=ground, mirror=True
        ),
        CRF_GRID,
        cv=KFold(3, shuffle=True, random_state=seed),
        n_jobs=n_jobs,
        refit=False,
    )
    search.fit(X_seq, y_seq)
    crf = GroupOutlierCRF(
        image_size=group.image_size,
        orientation=orientation,
        ground=ground,
        mirror=True,
        **search.best_params_,
    ).fit(X_seq, y_seq)
    crf_cv = {
        json.dumps(p, sort_keys=True): float(m)
        for p, m in zip(
            search.cv_results_["params"], search.cv_results_["mean_test_score"], strict=True
        )
    }
    report["crf"] = {
        "best_params": search.best_params_,
        "cv_macro_f1": float(search.best_score_),
        "cv_macro_f1_by_feature_set": {
            fs: max(v for k, v in crf_cv.items() if f'"{fs}"' in k)
            for fs in CRF_GRID["feature_set"]
        },
    }
    timings["crf_s"] = time.perf_counter() - t

    # -- SVMs --------------------------------------------------------------------------------
    form = data["formation"]
    train_idx = form.indices("train")
    groups_train = form.member_groups(train_idx)
    kinds_train = form.formations(train_idx)
    bins_train = form.angle_bins(train_idx)
    t = time.perf_counter()
    # Probabilities are not needed (the Perceiver decides by predict), so no calibration; the
    # support vectors are kept at float32 precision so that the models ship under 5 MB.
    svm_options = {
        **SVM_GRID,
        "calibrate": False,
        "round_support_vectors": True,
        "n_jobs": n_jobs,
        "random_state": seed,
    }
    candidates = {}
    for encoding in ENCODINGS:
        _log(f"formation SVM ({encoding} encoding): grid search on {len(groups_train)} frames")
        candidates[encoding] = formation_classifier(
            features=PoseFeatures(encoding=encoding, orientation=orientation, ground=ground),
            mirror="formation" if MIRRORED[encoding] else None,
            **svm_options,
        ).fit(groups_train, kinds_train)
    encoding = max(ENCODINGS, key=lambda e: (candidates[e].cv_score_, e == "paper"))
    formation_clf = candidates[encoding]
    timings["formation_svm_s"] = time.perf_counter() - t
    report["encoding"] = {
        "chosen": encoding,
        "cv_f1": {e: c.cv_score_ for e, c in candidates.items()},
        "best_params": {e: c.best_params_ for e, c in candidates.items()},
    }
    t = time.perf_counter()
    _log(f"angle SVM ({encoding} encoding + formation)")
    angle_clf = angle_classifier(
        features=PoseFeatures(encoding=encoding, orientation=orientation, ground=ground),
        mirror="angle" if MIRRORED[encoding] else None,
        **svm_options,
    ).fit(with_formations(groups_train, kinds_train), bins_train)
    timings["angle_svm_s"] = time.perf_counter() - t
    t = time.perf_counter()
    _log(f"joint SVM ({encoding} encoding)")
    joint_clf = joint_classifier(
        features=PoseFeatures(encoding=encoding, orientation=orientation, ground=ground),
        mirror="joint" if MIRRORED[encoding] else None,
        **svm_options,
    ).fit(groups_train, [joint_label(k, b) for k, b in zip(kinds_train, bins_train, strict=True)])
    timings["joint_svm_s"] = time.perf_counter() - t
    report["svm"] = {
        name: {
            "best_params": clf.best_params_,
            "cv_f1": clf.cv_score_,
            "support_vectors": clf.n_support_vectors_,
            "classes": len(clf.classes_),
        }
        for name, clf in (("formation", formation_clf), ("angle", angle_clf), ("joint", joint_clf))
    }
    rules = RuleBasedFormation().fit(groups_train, kinds_train)
    report["rules"] = {
        "min_score": rules.min_score_,
        "side_third": rules.side_third_,
        "training_accuracy": getattr(rules, "training_accuracy_", None),
    }

    # -- evaluation --------------------------------------------------------------------------
    t = time.perf_counter()
    models = {"crf": crf, "formation": formation_clf, "angle": angle_clf, "joint": joint_clf}
    saved = {"orientation": orientation_reg, **models}
    confusions: dict[str, Any] = {}
    test = evaluate(models, rules, data["group"], data["formation"], "test", candidates, confusions)
    shifted = evaluate(
        models,
        rules,
        data["group_shifted"],
        data["formation_shifted"],
        "shifted",
        candidates,
        confusions,
    )
    timings["evaluation_s"] = time.perf_counter() - t
    report.update(test)
    report["shifted"] = shifted
    report["paper"] = {k: PAPER[k] for k in HEADLINE_KEYS}
    report["_models"] = saved
    report["_confusions"] = confusions
    return report


def evaluate(
    models: dict[str, Any],
    rules: Any,
    group: Any,
    form: Any,
    name: str,
    candidates: dict[str, Any],
    confusions: dict[str, Any],
) -> dict[str, Any]:
    """Tables I-IV (and the extra figures) of the models on one group set and formation set."""
    from perception.classifiers import joint_label, per_class_scores, split_joint_label
    from perception.crf import group_outlier_scores
    from perception.features import with_formations

    split = "test" if name == "test" else None
    out: dict[str, Any] = {}

    # Table I
    g_idx = group.indices(split)
    X_seq, y_seq = group.sequences(g_idx)
    crf_pred = models["crf"].predict(X_seq)
    table1 = group_outlier_scores(y_seq, crf_pred)
    out["table1"] = table1
    out["group_outlier_f1"] = table1["macro_f1"]
    hard = group.arrays["hard_outlier"][g_idx].astype(bool)
    if hard.any():
        out["table1_hard_frames"] = group_outlier_scores(
            [y for y, h in zip(y_seq, hard, strict=True) if h],
            [p for p, h in zip(crf_pred, hard, strict=True) if h],
        )
    confusions[f"{name}_group_outlier"] = (sum(y_seq, []), sum(crf_pred, []), ["G", "O"])

    # End to end on the group set: the CRF's members into the formation classifier.
    kinds_g = group.formations(g_idx)
    filtered = [
        seq[np.array([p == "G" for p in pred], dtype=bool)] if len(seq) else seq
        for seq, pred in zip(X_seq, crf_pred, strict=True)
    ]
    e2e = models["formation"].predict(filtered)
    oracle = models["formation"].predict(group.member_groups(g_idx))
    out["end_to_end_formation_accuracy"] = float(np.mean(e2e == kinds_g))
    out["true_members_formation_accuracy"] = float(np.mean(oracle == kinds_g))

    # Tables II-IV
    f_idx = form.indices(split)
    groups = form.member_groups(f_idx)
    kinds = form.formations(f_idx)
    bins = form.angle_bins(f_idx)
    formations = list(PAPER_FORMATIONS)
    pred_kind = models["formation"].predict(groups)
    pred_rule = rules.predict(groups)
    pathi = np.array([b in PATHI_VIEWS[k] for k, b in zip(kinds, bins, strict=True)])
    table2: dict[str, Any] = {
        "all_views": per_class_scores(kinds, pred_kind, formations),
        "pathi_views": per_class_scores(kinds[pathi], pred_kind[pathi], formations),
        "rule_all_views": per_class_scores(kinds, pred_rule, formations),
        "rule_pathi_views": per_class_scores(kinds[pathi], pred_rule[pathi], formations),
        "pathi_view_frames": int(pathi.sum()),
        "rule_no_decision_rate": float(np.mean(pred_rule == "none")),
    }
    for encoding, clf in candidates.items():
        table2[f"encoding_{encoding}_f1"] = per_class_scores(
            kinds, clf.predict(groups), formations
        )["weighted"]["f1"]
    out["table2"] = table2
    out["formation_f1"] = table2["all_views"]["weighted"]["f1"]
    out["formation_f1_pathi_views"] = table2["pathi_views"]["weighted"]["f1"]
    out["rule_formation_f1"] = table2["rule_pathi_views"]["weighted"]["f1"]
    out["rule_formation_f1_all_views"] = table2["rule_all_views"]["weighted"]["f1"]
    confusions[f"{name}_formation"] = (kinds, pred_kind, formations)
    confusions[f"{name}_formation_rules"] = (kinds, pred_rule, formations + ["none"])

    pred_bin = models["angle"].predict(with_formations(groups, pred_kind))
    true_form_bin = models["angle"].predict(with_formations(groups, kinds))
    bin_names = [str(b) for b in VIEW_BINS_DEG]
    table3 = per_class_scores(bins, pred_bin, bin_names)
    out["table3"] = table3
    out["angle_f1"] = table3["weighted"]["f1"]
    out["angle_f1_true_formation"] = per_class_scores(bins, true_form_bin, bin_names)["weighted"][
        "f1"
    ]
    confusions[f"{name}_angle"] = (bins, pred_bin, bin_names)

    joint_true = np.array([joint_label(k, b) for k, b in zip(kinds, bins, strict=True)])
    joint_pred = models["joint"].predict(groups)
    cascade = np.array([joint_label(k, b) for k, b in zip(pred_kind, pred_bin, strict=True)])
    cells: dict[str, dict[str, Any]] = {}
    for kind in formations:
        cells[kind] = {}
        for b in VIEW_BINS_DEG:
            m = (kinds == kind) & (bins == b)
            if not m.any():
                continue
            cells[kind][str(b)] = {
                "frames": int(m.sum()),
                "joint_accuracy": float(np.mean(joint_pred[m] == joint_true[m])),
                "rule_formation_accuracy": float(np.mean(pred_rule[m] == kinds[m])),
            }
    out["table4"] = cells
    out["joint_accuracy"] = float(np.mean(joint_pred == joint_true))
    out["cascade_joint_accuracy"] = float(np.mean(cascade == joint_true))
    out["rule_joint_accuracy"] = float(np.mean(pred_rule == kinds))
    out["joint_formation_accuracy"] = float(
        np.mean(np.array([split_joint_label(j)[0] for j in joint_pred]) == kinds)
    )
    labels = sorted(
        set(joint_true) | set(models["joint"].classes_),
        key=lambda s: (formations.index(split_joint_label(s)[0]), split_joint_label(s)[1]),
    )
    confusions[f"{name}_joint"] = (joint_true, joint_pred, labels)
    out["test_frames"] = {"group": len(g_idx), "formation": len(f_idx)}
    return out


# ------------------------------------------------------------------------------ outputs
def save_models(models: dict[str, Any], directory: Path, report: dict[str, Any]) -> dict[str, Any]:
    """Write the four model files; returns their paths and sizes."""
    from perception.model_io import SUFFIX, save_model

    files: dict[str, Any] = {}
    for name, model in models.items():
        if name not in MODEL_NAMES:
            continue
        meta = {
            "name": name,
            "trained_by": "fjoin train perception",
            "seed": report["datasets"]["formation"].get("seed"),
            "test": {k: report.get(k) for k in HEADLINE_KEYS},
            "datasets": {k: v["frames"] for k, v in report["datasets"].items()},
        }
        path = save_model(model, directory / f"{name}{SUFFIX}", _jsonable(meta))
        files[name] = {"path": str(path), "bytes": path.stat().st_size}
    files["total_bytes"] = sum(v["bytes"] for v in files.values())
    return files


def write_confusion_matrices(confusions: dict[str, Any], directory: Path) -> list[str]:
    """One PNG per confusion matrix (matplotlib, Agg backend)."""
    import matplotlib.pyplot as plt
    from sklearn.metrics import ConfusionMatrixDisplay

    paths = []
    for name, (y_true, y_pred, labels) in confusions.items():
        labels = [str(v) for v in labels]
        size = max(4.0, 0.32 * len(labels) + 2.5)
        fig, ax = plt.subplots(figsize=(size, size), dpi=100)
        ConfusionMatrixDisplay.from_predictions(
            [str(v) for v in y_true],
            [str(v) for v in y_pred],
            labels=labels,
            ax=ax,
            colorbar=False,
            xticks_rotation="vertical",
            include_values=len(labels) <= 12,
        )
        ax.set_title(name.replace("_", " "))
        fig.tight_layout()
        path = directory / f"confusion_{name}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(str(path))
    return paths


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, float):
        return round(obj, 4)
    return obj


def format_tables(report: dict[str, Any]) -> str:
    """The paper's Tables I-IV side by side with the paper's figures, test and shifted sets."""
    sh = report["shifted"]
    lines: list[str] = []

    def row(label: str, paper: Any, ours: Any, shifted: Any) -> None:
        def fmt(v: Any) -> str:
            return "-" if v is None else f"{v:.2f}" if isinstance(v, float) else str(v)

        lines.append(f"  {label:<28}{fmt(paper):>8}{fmt(ours):>8}{fmt(shifted):>9}")

    def header(title: str) -> None:
        lines.append("")
        lines.append(title)
        lines.append(f"  {'':<28}{'paper':>8}{'ours':>8}{'shifted':>9}")

    t1, s1 = report["table1"], sh["table1"]
    header("Table I: group membership (CRF, per person)")
    for cls in ("group", "outlier"):
        for m in ("precision", "recall", "f1"):
            row(f"{cls} {m}", PAPER[f"{cls}_{m}"], t1[f"{cls}_{m}"], s1[f"{cls}_{m}"])
    row("avg F1", PAPER["group_outlier_f1"], t1["macro_f1"], s1["macro_f1"])
    row("frames entirely right", None, t1["sequence_accuracy"], s1["sequence_accuracy"])
    if "table1_hard_frames" in report:
        row(
            "avg F1, hard-outlier frames",
            None,
            report["table1_hard_frames"]["macro_f1"],
            sh.get("table1_hard_frames", {}).get("macro_f1"),
        )
    crf = report["crf"]
    by_set = ", ".join(f"{k} {v:.3f}" for k, v in crf["cv_macro_f1_by_feature_set"].items())
    lines.append(f"  CRF {crf['best_params']} (CV macro F1 by feature set: {by_set})")
    ori = report.get("orientation", {})
    if "test" in ori:
        lines.append(
            f"  orientation: yaw error median {ori['test']['yaw_error_deg_median']:.1f} deg "
            f"(shifted {ori['shifted']['yaw_error_deg_median']:.1f}), ground error median "
            f"{ori['test']['ground_error_m_median']:.2f} m "
            f"(shifted {ori['shifted']['ground_error_m_median']:.2f}; the ground plane alone "
            f"{ori['test']['plane_ground_error_m_median']:.2f}, "
            f"shifted {ori['shifted']['plane_ground_error_m_median']:.2f})"
        )

    t2, s2 = report["table2"], sh["table2"]
    header("Table II: F-formation, F1 on Pathi et al.'s views (SVM | rules)")
    for kind in PAPER_FORMATIONS:
        row(
            f"{kind} SVM",
            PAPER["formation_f1_per_class"][kind],
            t2["pathi_views"]["per_class"][kind]["f1"],
            s2["pathi_views"]["per_class"][kind]["f1"],
        )
        row(
            f"{kind} rules",
            PAPER["rule_formation_f1_per_class"][kind],
            t2["rule_pathi_views"]["per_class"][kind]["f1"],
            s2["rule_pathi_views"]["per_class"][kind]["f1"],
        )
    row(
        "avg (weighted) SVM",
        PAPER["formation_f1"],
        report["formation_f1_pathi_views"],
        sh["formation_f1_pathi_views"],
    )
    row(
        "avg (weighted) rules",
        PAPER["rule_formation_f1"],
        report["rule_formation_f1"],
        sh["rule_formation_f1"],
    )
    row("all views: SVM", None, report["formation_f1"], sh["formation_f1"])
    row(
        "all views: rules",
        None,
        report["rule_formation_f1_all_views"],
        sh["rule_formation_f1_all_views"],
    )
    row(
        "all views: rules undecided", None, t2["rule_no_decision_rate"], s2["rule_no_decision_rate"]
    )
    for enc in ENCODINGS:
        row(
            f"all views: {enc} encoding",
            None,
            t2.get(f"encoding_{enc}_f1"),
            s2.get(f"encoding_{enc}_f1"),
        )
    row(
        "end to end (CRF -> SVM) acc.",
        None,
        report["end_to_end_formation_accuracy"],
        sh["end_to_end_formation_accuracy"],
    )
    cv_f1 = ", ".join(f"{k} {v:.4f}" for k, v in report["encoding"]["cv_f1"].items())
    lines.append(f"  encoding chosen by CV: {report['encoding']['chosen']} (CV F1 {cv_f1})")

    t3, s3 = report["table3"], sh["table3"]
    header("Table III: approach angle, F1 (formation from the SVM)")
    for b in VIEW_BINS_DEG:
        row(
            f"{b:+d} deg",
            PAPER["angle_f1_per_bin"][b],
            t3["per_class"][str(b)]["f1"],
            s3["per_class"][str(b)]["f1"],
        )
    row("avg (weighted)", PAPER["angle_f1"], report["angle_f1"], sh["angle_f1"])
    row(
        "avg, true formation given",
        None,
        report["angle_f1_true_formation"],
        sh["angle_f1_true_formation"],
    )

    header("Table IV: joint formation + angle accuracy (SVM | rules' formation accuracy)")
    for kind in PAPER_FORMATIONS:
        for b in VIEW_BINS_DEG:
            ours = report["table4"].get(kind, {}).get(str(b))
            shift = sh["table4"].get(kind, {}).get(str(b))
            p_ours, p_rule = PAPER["table4"][kind][b]
            label = f"{kind} {b:+d}"
            if ours is None:
                row(f"{label} (folded onto -90)", f"{p_ours:.2f}|{p_rule:.2f}", None, None)
                continue
            lines.append(
                f"  {label:<28}{p_ours:>5.2f}|{p_rule:.2f}"
                f"{ours['joint_accuracy']:>6.2f}|{ours['rule_formation_accuracy']:.2f}"
                f"{shift['joint_accuracy'] if shift else float('nan'):>6.2f}|"
                f"{shift['rule_formation_accuracy'] if shift else float('nan'):.2f}"
            )
    lines.append(
        f"  {'avg':<28}{PAPER['joint_accuracy']:>5.2f}|{PAPER['rule_joint_accuracy']:.2f}"
        f"{report['joint_accuracy']:>6.2f}|{report['rule_joint_accuracy']:.2f}"
        f"{sh['joint_accuracy']:>6.2f}|{sh['rule_joint_accuracy']:.2f}"
    )
    row(
        "cascade (formation, angle)",
        None,
        report["cascade_joint_accuracy"],
        sh["cascade_joint_accuracy"],
    )
    t = report.get("timings", {})
    files = report.get("model_files", {})
    lines.append("")
    lines.append(f"timings [s]: {', '.join(f'{k} {v:.1f}' for k, v in t.items())}")
    if files:
        lines.append(
            f"models: {files['total_bytes'] / 1e6:.2f} MB in {Path(files['crf']['path']).parent}"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
