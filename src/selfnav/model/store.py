"""A model on disk: a directory with ``weights.safetensors`` and ``model.json``.

Safetensors holds raw tensors and a JSON header, so loading runs no code (no
pickle, unlike ``torch.save``). ``model.json`` says what the network expects
(image type, downsampling, pixel mapping, how the goal enters), how it was
trained (training-set summary, profile, seed, versions) and the SHA-256 of the
weights, so a corrupted or truncated file is refused with a clear message.
"""

from __future__ import annotations

import hashlib
import json
import platform
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfnav import atomic
from selfnav.model.numpy_net import NumpyCNN, numpy_network
from selfnav.model.spec import (
    CLASSES,
    MODEL_FORMAT,
    PIXEL_MAPPING,
    DecisionRule,
    ModelError,
    ModelSpec,
    parse_format,
)

WEIGHTS_FILE = "weights.safetensors"
META_FILE = "model.json"


def goal_handling(spec: ModelSpec) -> str:
    """How the goal reaches the network, for model.json."""
    if spec.rows == 2:
        return "compass row: each column's beam bearing relative to the goal bearing"
    return "none in the image (collision avoidance only); an output bias can steer to the goal"


@dataclass
class Model:
    """A loaded model: its spec, its tensors (float32 numpy) and its metadata."""

    spec: ModelSpec
    tensors: dict[str, NDArray[np.float32]]
    metadata: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    def numpy_net(self) -> NumpyCNN:
        """The torch-free forward pass for these weights (an ensemble's: the mean)."""
        return numpy_network(self.spec, self.tensors)

    @property
    def decision_rule(self) -> DecisionRule:
        """A multi-label model's decision rule (``model.json``'s, else the default)."""
        return DecisionRule.from_dict(self.metadata.get("decision_rule"))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def versions() -> dict[str, str]:
    """Versions of what made a model, for model.json."""
    from selfnav._version import __version__

    out = {"selfnav": __version__, "numpy": np.__version__, "python": platform.python_version()}
    try:
        import torch

        out["torch"] = torch.__version__
    except ImportError:  # pragma: no cover - training always has torch
        pass
    return out


def save_model(
    directory: str | Path,
    spec: ModelSpec,
    tensors: dict[str, NDArray],
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Write ``tensors`` (names and shapes of ``spec.tensor_shapes()``) and metadata."""
    from safetensors.numpy import save_file

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in tensors.items()}
    _check_tensors(spec, arrays, "tensors to save")
    weights = directory / WEIGHTS_FILE
    from safetensors import SafetensorError

    try:
        with atomic.atomic_path(weights) as tmp:
            save_file(arrays, str(tmp), metadata={"format": MODEL_FORMAT})
    except SafetensorError as exc:  # e.g. a full disk, reported as the library's own error
        raise OSError(f"cannot write {weights} ({exc})") from None
    meta = dict(metadata or {})
    meta.update(
        {
            "format": MODEL_FORMAT,
            "architecture": "selfnav-cnn/1 (SPEC section 7)",
            "classes": list(CLASSES),
            "image": spec.to_dict(),
            "pixels": PIXEL_MAPPING,
            "goal_handling": goal_handling(spec),
            "weights": {"file": WEIGHTS_FILE, "sha256": _sha256(weights)},
        }
    )
    meta.setdefault("versions", versions())
    meta.setdefault("created_utc", datetime.now(timezone.utc).isoformat(timespec="seconds"))
    atomic.write_json(directory / META_FILE, meta)
    return directory


def _check_tensors(spec: ModelSpec, tensors: dict[str, NDArray], where: str) -> None:
    expected = spec.tensor_shapes()
    missing = sorted(set(expected) - set(tensors))
    if missing:
        raise ModelError(f"{where}: missing tensors {missing}")
    extra = sorted(set(tensors) - set(expected))
    if extra:
        raise ModelError(f"{where}: unexpected tensors {extra}")
    for name, shape in expected.items():
        if tuple(tensors[name].shape) != shape:
            raise ModelError(
                f"{where}: tensor {name} has shape {tuple(tensors[name].shape)}, expected {shape}"
            )
        if not np.all(np.isfinite(tensors[name])):
            raise ModelError(f"{where}: tensor {name} holds NaN or infinite values")


def is_model_dir(path: str | Path) -> bool:
    """Whether ``path`` looks like a model directory (has model.json)."""
    return (Path(path) / META_FILE).is_file()


def load_model(directory: str | Path) -> Model:
    """Read a model directory, checking format version, checksum, names and shapes."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    directory = Path(directory)
    meta_path = directory / META_FILE
    if not meta_path.is_file():
        raise ModelError(f"{directory}: not a model directory (no {META_FILE})")
    try:
        meta = json.loads(meta_path.read_bytes().decode("utf-8"))
    except (ValueError, RecursionError) as exc:
        raise ModelError(f"{meta_path}: not valid UTF-8 JSON ({str(exc)[:100]})") from None
    if not isinstance(meta, dict):
        raise ModelError(f"{meta_path}: expected a JSON object")
    parse_format(meta.get("format"))
    spec = ModelSpec.from_dict(meta.get("image"))
    info = meta.get("weights", {})
    if not isinstance(info, dict):
        raise ModelError(f"{meta_path}: 'weights' must be an object (file, sha256), got {info!r}")
    name = info.get("file", WEIGHTS_FILE)
    if not isinstance(name, str) or not name or Path(name).name != name:
        raise ModelError(f"{meta_path}: 'weights.file' must be a file name, got {name!r}")
    weights = directory / name
    if not weights.is_file():
        raise ModelError(f"{directory}: weights file {weights.name} is missing")
    expected_sha = info.get("sha256")
    if expected_sha and _sha256(weights) != expected_sha:
        raise ModelError(
            f"{weights}: corrupted or truncated (SHA-256 differs from the one in {META_FILE})"
        )
    try:
        tensors = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as exc:
        raise ModelError(f"{weights}: not a readable safetensors file ({exc})") from None
    tensors = {k: v.astype(np.float32, copy=False) for k, v in tensors.items()}
    _check_tensors(spec, tensors, str(weights))
    return Model(spec, tensors, meta, directory)
