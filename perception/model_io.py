"""Safe model files: no unpickling of arbitrary code, a format and version check, clear errors.

A fjoin model file (``.fjm``) is a zip archive holding

* ``fjoin_model.json``: ``{"format": "fjoin-model", "format_version": 1, "kind": "sklearn" |
  "crf", "class": "module.Class", "versions": {...}, "metadata": {...}}``;
* for ``kind="sklearn"``: ``model.skops``, the estimator in skops' format, loaded only after
  every type it names is checked against :data:`TRUSTED_TYPES` (an allow-list of the
  scikit-learn, numpy and fjoin classes our models are made of; anything else is refused);
* for ``kind="crf"``: ``model.crfsuite``, crfsuite's own binary model file, the
  :class:`~perception.crf.GroupOutlierCRF` parameters in the JSON (``crf["params"]``) and, for
  the geometric feature set, its orientation regressor as ``orientation.skops`` and its ground
  regressor, when it has one, as ``ground.skops`` (both checked as above).

Errors: a missing file raises :class:`MissingModelError` (a ``FileNotFoundError``) saying how to
make one; anything unreadable, of another format, of a newer format version, with untrusted
types or a broken payload raises :class:`ModelFileError` naming the file and the problem. A
model written with another scikit-learn version loads with a warning.
"""

from __future__ import annotations

import importlib
import io
import json
import warnings
import zipfile
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

FORMAT = "fjoin-model"
FORMAT_VERSION = 1
SUFFIX = ".fjm"
META_NAME = "fjoin_model.json"
SKOPS_NAME = "model.skops"
CRF_NAME = "model.crfsuite"
ORIENTATION_NAME = "orientation.skops"  # a CRF's orientation regressor, when it has one
GROUND_NAME = "ground.skops"  # a CRF's ground regressor, when it has one

# Types a fjoin model may contain beyond what skops trusts by default.
TRUSTED_TYPES: frozenset[str] = frozenset(
    {
        "perception.classifiers.SVMClassifier",
        "perception.features.PoseFeatures",
        "perception.features.OrientationRegressor",
        "perception.features.GroundRegressor",
        "perception.features.GroundCamera",
        "sklearn.frozen._frozen.FrozenEstimator",
        "sklearn.neural_network._multilayer_perceptron.MLPRegressor",
        "sklearn.neural_network._stochastic_optimizers.AdamOptimizer",
        "sklearn.calibration.CalibratedClassifierCV",
        "sklearn.calibration._CalibratedClassifier",
        "sklearn.calibration._SigmoidCalibration",
        "sklearn.model_selection._split.StratifiedKFold",
        "sklearn.pipeline.Pipeline",
        "sklearn.preprocessing._data.StandardScaler",
        "sklearn.preprocessing._label.LabelEncoder",
        "sklearn.svm._classes.SVC",
        "builtins.tuple",
        "numpy.dtype",
        "numpy.ndarray",
        "numpy.float64",
        "numpy.int64",
        "numpy.int32",
        "numpy.str_",
    }
)


MODELS_DIR = Path(__file__).resolve().parent / "models"  # the models shipped with fjoin
SHIPPED_MODELS: tuple[str, ...] = ("orientation", "crf", "formation", "angle", "joint")


def default_model_path(name: str) -> Path:
    """Path of a shipped model, ``perception/models/NAME.fjm`` (``fjoin train perception``)."""
    if name not in SHIPPED_MODELS:
        raise ValueError(f"unknown model {name!r}; shipped: {', '.join(SHIPPED_MODELS)}")
    return MODELS_DIR / f"{name}{SUFFIX}"


def load_default(name: str) -> Any:
    """Load a shipped model by name (``"crf"``, ``"formation"``, ``"angle"``, ``"joint"``,
    ``"orientation"``)."""
    return load_model(default_model_path(name))


class ModelFileError(RuntimeError):
    """A model file that cannot be used: wrong format, newer version, untrusted or corrupt."""


class MissingModelError(ModelFileError, FileNotFoundError):
    """No model file where one was expected."""


def _versions() -> dict[str, str]:
    out: dict[str, str] = {}
    for dist in ("scikit-learn", "skops", "python-crfsuite", "sklearn-crfsuite", "numpy", "fjoin"):
        try:
            out[dist] = importlib_metadata.version(dist)
        except importlib_metadata.PackageNotFoundError:
            continue
    return out


def _class_path(obj: Any) -> str:
    return f"{type(obj).__module__}.{type(obj).__qualname__}"


def save_model(obj: Any, path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
    """Write ``obj`` (a fitted scikit-learn estimator or GroupOutlierCRF) to ``path``.

    ``metadata`` must be JSON-serialisable (e.g. training figures, dataset schema version).
    """
    from perception.crf import GroupOutlierCRF

    path = Path(path)
    meta: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "class": _class_path(obj),
        "versions": _versions(),
        "metadata": dict(metadata or {}),
    }
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        if isinstance(obj, GroupOutlierCRF):
            if not hasattr(obj, "model_bytes_"):
                raise ValueError("cannot save an unfitted GroupOutlierCRF")
            import skops.io as sio

            meta["kind"] = "crf"
            params = obj.get_params(deep=False)
            orientation = params.pop("orientation", None)
            ground = params.pop("ground", None)
            params["image_size"] = list(obj.image_size)
            meta["crf"] = {
                "params": params,
                "classes": [str(c) for c in obj.classes_],
                "n_sequences": int(obj.n_sequences_),
                "orientation": orientation is not None,
                "ground": ground is not None,
            }
            zf.writestr(CRF_NAME, obj.model_bytes_)
            if orientation is not None:
                zf.writestr(ORIENTATION_NAME, sio.dumps(orientation))
            if ground is not None:
                zf.writestr(GROUND_NAME, sio.dumps(ground))
        else:
            import skops.io as sio

            meta["kind"] = "sklearn"
            skops_buffer = io.BytesIO()
            sio.dump(obj, skops_buffer)
            zf.writestr(SKOPS_NAME, skops_buffer.getvalue())
        zf.writestr(META_NAME, json.dumps(meta, indent=2, sort_keys=True))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(buffer.getvalue())
    tmp.replace(path)  # never leave a half-written model behind
    return path


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The checked header of a model file (format, version, kind, class, metadata)."""
    path = Path(path)
    with _open(path) as zf:
        return _check_meta(path, zf)


def load_model(path: str | Path, expected_class: type | None = None) -> Any:
    """Load a model file written by :func:`save_model`, checking format, version and types."""
    path = Path(path)
    with _open(path) as zf:
        meta = _check_meta(path, zf)
        if expected_class is not None:
            want = f"{expected_class.__module__}.{expected_class.__qualname__}"
            if meta["class"] != want:
                raise ModelFileError(f"{path}: holds a {meta['class']}, expected a {want}")
        if meta["kind"] == "crf":
            return _load_crf(path, zf, meta)
        return _load_sklearn(path, zf, meta)


def _open(path: Path) -> zipfile.ZipFile:
    if not path.exists():
        raise MissingModelError(
            f"model file {path} does not exist; train one with `fjoin train perception`"
        )
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ModelFileError(
            f"{path}: not a fjoin model file (not a readable zip: {exc})"
        ) from None


def _read(path: Path, zf: zipfile.ZipFile, name: str) -> bytes:
    try:
        return zf.read(name)
    except KeyError:
        raise ModelFileError(f"{path}: corrupt model file, {name} is missing") from None
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise ModelFileError(f"{path}: corrupt model file, cannot read {name}: {exc}") from None


def _check_meta(path: Path, zf: zipfile.ZipFile) -> dict[str, Any]:
    raw = _read(path, zf, META_NAME)
    try:
        meta = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{path}: corrupt model header {META_NAME}: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not a fjoin model file (format is not {FORMAT!r})")
    version = meta.get("format_version")
    if not isinstance(version, int):
        raise ModelFileError(f"{path}: model header has no integer format_version")
    if version > FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: model format version {version} is newer than this fjoin reads "
            f"({FORMAT_VERSION}); upgrade fjoin or retrain with `fjoin train perception`"
        )
    if meta.get("kind") not in ("sklearn", "crf") or not isinstance(meta.get("class"), str):
        raise ModelFileError(f"{path}: model header has an unknown kind {meta.get('kind')!r}")
    saved = meta.get("versions", {}).get("scikit-learn")
    current = _versions().get("scikit-learn")
    if meta["kind"] == "sklearn" and saved and current and saved != current:
        warnings.warn(
            f"{path} was written with scikit-learn {saved}, this is {current}; "
            "retrain with `fjoin train perception` if predictions look wrong",
            stacklevel=3,
        )
    return meta


def _load_sklearn(path: Path, zf: zipfile.ZipFile, meta: dict[str, Any]) -> Any:
    obj = _load_skops(path, _read(path, zf, SKOPS_NAME))
    if _class_path(obj) != meta["class"]:
        raise ModelFileError(f"{path}: header says {meta['class']} but holds {_class_path(obj)}")
    return obj


def _load_skops(path: Path, payload: bytes) -> Any:
    import skops.io as sio

    try:
        untrusted = sio.get_untrusted_types(data=payload)
    except Exception as exc:  # skops raises several types on a broken archive
        raise ModelFileError(f"{path}: corrupt model payload: {exc}") from None
    refused = sorted(set(untrusted) - TRUSTED_TYPES)
    if refused:
        raise ModelFileError(f"{path}: refuses to load untrusted types: {', '.join(refused)}")
    try:
        return sio.loads(payload, trusted=list(untrusted))
    except Exception as exc:
        raise ModelFileError(f"{path}: corrupt model payload: {exc}") from None


def _load_crf(path: Path, zf: zipfile.ZipFile, meta: dict[str, Any]) -> Any:
    import pycrfsuite

    crf_meta = meta.get("crf")
    if not isinstance(crf_meta, dict) or not isinstance(crf_meta.get("params"), dict):
        raise ModelFileError(f"{path}: CRF model header has no parameters")
    module, _, name = meta["class"].rpartition(".")
    if meta["class"] != "perception.crf.GroupOutlierCRF":
        raise ModelFileError(f"{path}: unknown CRF class {meta['class']!r}")
    cls = getattr(importlib.import_module(module), name)
    params = dict(crf_meta["params"])
    params["image_size"] = tuple(params.get("image_size", (640, 480)))
    if crf_meta.get("orientation"):
        params["orientation"] = _load_skops(path, _read(path, zf, ORIENTATION_NAME))
    if crf_meta.get("ground"):
        params["ground"] = _load_skops(path, _read(path, zf, GROUND_NAME))
    try:
        crf = cls(**params)
    except TypeError as exc:
        raise ModelFileError(f"{path}: CRF parameters do not fit this fjoin: {exc}") from None
    model = _read(path, zf, CRF_NAME)
    tagger = pycrfsuite.Tagger()
    try:
        tagger.open_inmemory(model)
    except Exception as exc:
        raise ModelFileError(f"{path}: corrupt crfsuite model: {exc}") from None
    import numpy as np

    crf.model_bytes_ = model
    crf.classes_ = np.array(crf_meta.get("classes", ["G", "O"]), dtype=object)
    crf.n_sequences_ = int(crf_meta.get("n_sequences", 0))
    crf._tagger_cache = tagger
    return crf
