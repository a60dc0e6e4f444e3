"""What a trained model is, independent of any framework: image type, pixels, tensors.

The network (SPEC section 7, *interpretation* of the paper's Table A1, after
MATLAB's digit-recognition example)::

    input (rows x 67, uint8 pixels minus the training set's mean image: MATLAB's 'zerocenter')
    conv 3x3 'same' 8  -> batch norm -> ReLU -> max pool 2x2 stride 2 (1x2 on one-row input)
    conv 3x3 'same' 16 -> batch norm -> ReLU -> max pool 1x2 stride 2
    conv 3x3 'same' 32 -> batch norm -> ReLU
    fully connected 3 -> softmax           (STRAIGHT, LEFT, RIGHT)

A **multi-label** model (``heads="multilabel"``, SPEC section 11) has the same
trunk and a fully connected layer of 6: three safety logits (sigmoid: the
probability that each move is safe, i.e. has a collision-free continuation)
and three progress values (metres: how much worse each move's best reachable
progress along the goal bearing is than the best move's, 0 for the best). A
:class:`DecisionRule` turns them into a move: the most promising of the moves
judged safe, the safest among near-ties; its thresholds live in ``model.json``.

A 3x3 'same' convolution over a one-row feature map only ever multiplies its
middle kernel row with data (the other rows meet zero padding and get zero
gradient), so on one-row maps it is stored as the 1x3 kernel it is: the same
function with no dead weights. Pooling floors odd widths, as MATLAB does
(67 -> 33 -> 16), so the fully connected layer sees 32 x 1 x 16 = 512 values.

An **ensemble** (``members`` = K > 1) is K networks of this shape, trained on the same
states with different seeds, whose logits are averaged before the head: one model, one
image, one decision. Its tensors carry the member's index (``member0.conv1.weight``).
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from selfnav.vocabulary import DECISIONS

#: Format written by this version; a newer one is refused with a clear error.
MODEL_FORMAT = "selfnav-model/1"
MODEL_FORMAT_VERSION = 1
#: Class order of the network's outputs (the paper's decisions 1, 2, 3).
CLASSES = DECISIONS
CHANNELS = (8, 16, 32)
BN_EPS = 1e-5
#: Output layers: the paper's softmax over the three moves, or per-move safety and progress.
HEADS = ("softmax", "multilabel")
#: With no candidate move, safety probabilities below this count as equal and the most
#: progress breaks the tie: onnxruntime's sigmoid returns 0 for logits below about -18,
#: where numpy's and torch's return some 1e-19, so there their orders would differ.
SAFETY_FLOOR = 1e-6
#: Most networks one model averages.
MAX_MEMBERS = 16


class ModelError(ValueError):
    """A model directory that cannot be used: missing, corrupted, newer, or mismatched."""


def parse_format(text: object) -> int:
    """The version number of a ``selfnav-model/N`` string, or a clear error."""
    match = re.fullmatch(r"selfnav-model/(\d+)", str(text))
    if not match:
        raise ModelError(f"model.json: format {text!r} is not a selfnav model ('selfnav-model/N')")
    version = int(match.group(1))
    if version > MODEL_FORMAT_VERSION:
        raise ModelError(
            f"model.json: format {text!r} is newer than this selfnav reads ({MODEL_FORMAT}); "
            "upgrade selfnav to use this model"
        )
    return version


@dataclass(frozen=True)
class ModelSpec:
    """The input a network expects and the shape of its layers.

    Attributes:
        rows: 1 (lidar row only, ``1x67``) or 2 (compass row on top, ``2x67``).
        width: image columns (67 for 667 beams, one every 10).
        downsampling: ``stride`` (every 10th beam) or ``min`` (nearest of each 10).
        beams: ranges per scan the model was trained on.
        max_range_m: lidar range mapped to pixel 255.
        fov_deg: lidar field of view the compass row was drawn for.
        heads: ``softmax`` (3 outputs, the paper's) or ``multilabel`` (3 safety
            logits and 3 progress values).
        members: networks whose logits the model averages (1: a single network).
    """

    rows: int = 2
    width: int = 67
    downsampling: Literal["stride", "min"] = "stride"
    beams: int = 667
    max_range_m: float = 5.6
    fov_deg: float = 240.0
    heads: Literal["softmax", "multilabel"] = "softmax"
    members: int = 1

    def __post_init__(self) -> None:
        if (
            isinstance(self.members, bool)
            or not isinstance(self.members, int)
            or not 1 <= self.members <= MAX_MEMBERS
        ):
            raise ModelError(
                f"ModelSpec.members must be a whole number in 1..{MAX_MEMBERS}, "
                f"got {self.members!r}"
            )
        if self.heads not in HEADS:
            raise ModelError(f"ModelSpec.heads must be one of {HEADS}, got {self.heads!r}")
        if self.rows not in (1, 2):
            raise ModelError(f"ModelSpec.rows must be 1 (1x67) or 2 (2x67), got {self.rows!r}")
        if self.width < 4:
            raise ModelError(f"ModelSpec.width must be >= 4, got {self.width!r}")
        if self.downsampling not in ("stride", "min"):
            raise ModelError(
                f"ModelSpec.downsampling must be 'stride' or 'min', got {self.downsampling!r}"
            )

    @classmethod
    def from_image_type(cls, image: str, **fields) -> ModelSpec:
        """``"1x67"`` or ``"2x67"`` (any width) to a spec."""
        match = re.fullmatch(r"([12])x(\d+)", str(image).strip().lower())
        if not match:
            raise ModelError(f"image type must be '1x67' or '2x67', got {image!r}")
        return cls(rows=int(match.group(1)), width=int(match.group(2)), **fields)

    @property
    def outputs(self) -> int:
        """Values the network puts out: 3 (softmax) or 6 (safety logits, progress)."""
        return 2 * len(CLASSES) if self.heads == "multilabel" else len(CLASSES)

    @property
    def image_type(self) -> str:
        """``"1x67"`` or ``"2x67"``."""
        return f"{self.rows}x{self.width}"

    def kernel_rows(self) -> tuple[int, int, int]:
        """Kernel heights of the three convolutions (3, or 1 on one-row maps)."""
        first = 3 if self.rows > 1 else 1
        return first, 1, 1

    def pooled_widths(self) -> tuple[int, int]:
        """Widths after the first and second pooling (67 -> 33 -> 16)."""
        w1 = self.width // 2
        return w1, w1 // 2

    def tensor_shapes(self) -> dict[str, tuple[int, ...]]:
        """Every stored tensor, framework-neutral (PyTorch's layouts and names; an
        ensemble's prefixed by each member's index)."""
        one = self.network().member_shapes()
        if self.members == 1:
            return one
        return {
            f"{member_prefix(i)}{name}": shape
            for i in range(self.members)
            for name, shape in one.items()
        }

    def network(self) -> ModelSpec:
        """The spec of one member network (itself for a single network)."""
        return self if self.members == 1 else replace(self, members=1)

    def split_members(self, tensors: dict[str, NDArray]) -> list[dict[str, NDArray]]:
        """Each member's tensors under the single network's names."""
        if self.members == 1:
            return [tensors]
        names = self.network().member_shapes()
        return [{n: tensors[f"{member_prefix(i)}{n}"] for n in names} for i in range(self.members)]

    def join_members(self, parts: list[dict[str, NDArray]]) -> dict[str, NDArray]:
        """The tensors of a model of ``len(parts)`` members (see :meth:`split_members`)."""
        if len(parts) != self.members:
            raise ModelError(
                f"an ensemble of {self.members} needs as many networks, got {len(parts)}"
            )
        if self.members == 1:
            return dict(parts[0])
        return {
            f"{member_prefix(i)}{n}": v for i, part in enumerate(parts) for n, v in part.items()
        }

    def member_shapes(self) -> dict[str, tuple[int, ...]]:
        """One network's tensors and shapes."""
        k1, k2, k3 = self.kernel_rows()
        c1, c2, c3 = CHANNELS
        shapes: dict[str, tuple[int, ...]] = {"input_mean": (self.rows, self.width)}
        for name, cin, cout, kh in (("1", 1, c1, k1), ("2", c1, c2, k2), ("3", c2, c3, k3)):
            shapes[f"conv{name}.weight"] = (cout, cin, kh, 3)
            shapes[f"conv{name}.bias"] = (cout,)
            for part in ("weight", "bias", "running_mean", "running_var"):
                shapes[f"bn{name}.{part}"] = (cout,)
        shapes["fc.weight"] = (self.outputs, c3 * self.pooled_widths()[1])
        shapes["fc.bias"] = (self.outputs,)
        return shapes

    def to_dict(self) -> dict:
        out: dict[str, Any] = {
            "type": self.image_type,
            "rows": self.rows,
            "width": self.width,
            "downsampling": self.downsampling,
            "beams": self.beams,
            "max_range_m": self.max_range_m,
            "fov_deg": self.fov_deg,
            "heads": self.heads,
        }
        if self.members != 1:  # only when set: a single network's model.json is as before
            out["members"] = self.members
        return out

    @classmethod
    def from_dict(cls, raw: object) -> ModelSpec:
        """A spec read from model.json, checked field by field (whole numbers where whole,
        finite and positive where physical)."""
        if not isinstance(raw, dict):
            raise ModelError("model.json: 'image' must be an object")

        def whole(key: str, default: int | None = None) -> int:
            value = raw.get(key, default)
            if value is None:
                raise ModelError(f"model.json: 'image.{key}' is missing")
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ModelError(
                    f"model.json: 'image.{key}' must be a whole number > 0, got {value!r}"
                )
            return value

        def positive(key: str, default: float) -> float:
            value = raw.get(key, default)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value > 0)
            ):
                raise ModelError(
                    f"model.json: 'image.{key}' must be a finite number > 0, got {value!r}"
                )
            return float(value)

        downsampling = raw.get("downsampling", "stride")
        if downsampling not in ("stride", "min"):
            raise ModelError(
                f"model.json: 'image.downsampling' must be 'stride' or 'min', got {downsampling!r}"
            )
        heads = raw.get("heads", "softmax")
        if heads not in HEADS:
            raise ModelError(f"model.json: 'image.heads' must be one of {HEADS}, got {heads!r}")
        fov = positive("fov_deg", 240.0)
        if fov > 360:
            raise ModelError(f"model.json: 'image.fov_deg' must be <= 360, got {fov!r}")
        members = whole("members", 1)
        if members > MAX_MEMBERS:
            raise ModelError(f"model.json: 'image.members' must be <= {MAX_MEMBERS}, got {members}")
        return cls(
            rows=whole("rows"),
            width=whole("width"),
            downsampling=downsampling,
            beams=whole("beams", 667),
            max_range_m=positive("max_range_m", 5.6),
            fov_deg=fov,
            heads=heads,
            members=members,
        )


def member_prefix(index: int) -> str:
    """The name prefix of an ensemble member's tensors."""
    return f"member{index}."


#: How pixels are made and fed, written into every model.json so a robot can check.
PIXEL_MAPPING = {
    "lidar_row": "round(255 * min(r, max_range_m) / max_range_m); +inf and NaN -> 255, -inf -> 0",
    "compass_row": "round(255 * (1 - |wrap(beam_bearing - goal_bearing)| / 180))",
    "input": "uint8 pixel values 0..255 as float, minus input_mean (MATLAB 'zerocenter')",
}


@dataclass(frozen=True)
class DecisionRule:
    """How a multi-label model's outputs become a move: the safest move that makes progress.

    A move is a candidate when its safety probability reaches ``safe_threshold``;
    among candidates the one with the most progress wins, except that a
    candidate within ``progress_margin_m`` of it that is safer by more than
    ``safety_margin`` takes its place. With no candidate, the safest move wins,
    probabilities below :data:`SAFETY_FLOOR` counting as equal and the most progress
    breaking ties. Other ties go to STRAIGHT, then LEFT, then RIGHT.

    Attributes:
        safe_threshold: smallest safety probability of a candidate, 0..1.
        progress_margin_m: progress differences below this count as ties, metres.
        safety_margin: how much safer a near-tie must be to win, 0..1.
    """

    safe_threshold: float = 0.5
    progress_margin_m: float = 0.05
    safety_margin: float = 0.05

    def __post_init__(self) -> None:
        if not 0.0 <= self.safe_threshold <= 1.0:
            raise ModelError(f"safe_threshold must be in 0..1, got {self.safe_threshold!r}")
        for name in ("progress_margin_m", "safety_margin"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ModelError(f"{name} must be finite and >= 0, got {value!r}")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, raw: Any) -> DecisionRule:
        if raw is None:
            return cls()
        if not isinstance(raw, dict):
            raise ModelError("model.json: 'decision_rule' must be an object")
        try:
            return cls(**{k: float(v) for k, v in raw.items()})
        except TypeError as exc:
            raise ModelError(f"model.json: bad 'decision_rule': {exc}") from None

    def choose(
        self,
        outputs: NDArray,
        factors: NDArray | None = None,
        allowed: NDArray | None = None,
    ) -> NDArray[np.int64]:
        """Move indices (0..2) for outputs (n, 6) ``[p_safe x 3, progress x 3]``.

        ``factors`` (n, 3), the output bias, scales each move's safety probability
        before the rule is applied (the paper's table steers the same way);
        ``allowed`` (n, 3) booleans rules moves out (a safety shield's veto).
        """
        out = np.asarray(outputs, dtype=np.float64).reshape(-1, 2 * len(CLASSES))
        safe, progress = out[:, :3], out[:, 3:]
        if factors is not None:
            safe = safe * np.asarray(factors, dtype=np.float64).reshape(-1, 3)
        if allowed is not None:
            mask = np.asarray(allowed, dtype=bool).reshape(-1, 3)
            safe = np.where(mask, safe, -np.inf)
        candidate = safe >= self.safe_threshold
        score = np.where(candidate, progress, -np.inf)
        best = np.argmax(score, axis=1)
        rows = np.arange(len(out))
        top = score[rows, best]
        # Near-ties in progress: the clearly safer one.
        near = candidate & (score >= top[:, None] - self.progress_margin_m)
        safer = np.where(near, safe, -np.inf)
        alt = np.argmax(safer, axis=1)
        take_alt = safer[rows, alt] > safe[rows, best] + self.safety_margin
        choice = np.where(take_alt, alt, best)
        none = ~candidate.any(axis=1)
        floored = np.where(np.isfinite(safe), np.maximum(safe, SAFETY_FLOOR), safe)
        tied = floored >= floored.max(axis=1, keepdims=True)
        safest = np.argmax(np.where(tied, progress, -np.inf), axis=1)
        return np.where(none, safest, choice).astype(np.int64)
