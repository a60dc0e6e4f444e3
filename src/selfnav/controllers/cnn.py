"""The CNN controller (SPEC section 8): a scan becomes an image, the network picks a move.

Plain argmax of the network's output, or the paper's *output-biased* CNN: the
outputs (softmax probabilities) are scaled by factors that depend on the sector
the robot faces and on ``x``, then the largest wins. A multi-label model (per-move
safety and progress, SPEC section 11) decides by its
:class:`~selfnav.model.spec.DecisionRule`, the bias factors scaling its safety
probabilities. The factor table is
configuration (:class:`OutputBiasTable`); the default is SPEC section 8's
*interpretation* of the paper's Table 1, of which only the east row is known.

Inference runs in numpy (:class:`selfnav.model.NumpyCNN`), so a robot needs no
PyTorch; ``backend="torch"`` runs the PyTorch network instead, for checking. An
exported ``.onnx`` file runs on onnxruntime (:class:`selfnav.model.onnx.OnnxNet`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from selfnav.data.images import DOWNSAMPLE_FACTOR, scan_pixels
from selfnav.decision import Decision
from selfnav.frames import SECTOR_HALF_WIDTH_DEG, heading_offset_deg
from selfnav.model.fused import SECTOR_ROWS, FusedDecider
from selfnav.model.spec import DecisionRule, ModelError
from selfnav.model.store import Model, load_model
from selfnav.readings import MAX_INVALID_FRACTION, check_bearings, check_scan
from selfnav.sim.lidar import LidarConfig

#: Decisions in the network's output order.
_DECISIONS = tuple(Decision)


def _default_coefficients() -> dict[str, tuple[tuple[float, float], ...]]:
    # factor = a + b * x, for (STRAIGHT, LEFT, RIGHT); S+ is the south sector with the goal
    # on the robot's left (offset > 0), S- with it on the right.
    return {
        "N": ((1, 2), (1, 0), (1, 0)),
        "E": ((1, 0), (1, 2), (1, -2)),
        "W": ((1, 0), (1, -2), (1, 2)),
        "S+": ((1, -2), (1, 2), (1, 0)),
        "S-": ((1, -2), (1, 0), (1, 2)),
    }


@dataclass(frozen=True)
class OutputBiasTable:
    """Output scale factors per sector, linear in the bias ``x``: ``a + b * x``.

    Attributes:
        coefficients: for each of ``N``, ``E``, ``W``, ``S+`` (south, goal on the
            left, offset > 0) and ``S-`` (offset < 0): three ``(a, b)`` pairs, for
            STRAIGHT, LEFT, RIGHT. Enter the paper's real Table 1 here when known;
            a constant factor is ``(value, 0)``.
    """

    coefficients: dict[str, tuple[tuple[float, float], ...]] = field(
        default_factory=_default_coefficients
    )

    def __post_init__(self) -> None:
        need = {"N", "E", "W", "S+", "S-"}
        if set(self.coefficients) != need:
            raise ValueError(
                f"OutputBiasTable needs rows {sorted(need)}, got {sorted(self.coefficients)}"
            )
        for key, row in self.coefficients.items():
            arr = np.asarray(row, dtype=float)
            if arr.shape != (3, 2) or not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"OutputBiasTable row {key!r} must be three finite (a, b) pairs, got {row!r}"
                )

    def max_bias(self) -> float:
        """The largest ``x`` for which no factor is negative (0.5 for SPEC section 8's)."""
        arr = np.asarray(list(self.coefficients.values()), dtype=float).reshape(-1, 2)
        falling = arr[:, 1] < 0
        return float(np.min(arr[falling, 0] / -arr[falling, 1])) if falling.any() else math.inf

    def factors(self, offset_deg: float, x: float) -> NDArray[np.float64]:
        """Factors (STRAIGHT, LEFT, RIGHT) for a heading offset from the goal, degrees."""
        off = float(offset_deg)
        if abs(off) <= SECTOR_HALF_WIDTH_DEG:
            key = "N"
        elif abs(off) >= 180.0 - SECTOR_HALF_WIDTH_DEG:
            key = "S+" if off > 0 else "S-"
        else:
            key = "E" if off > 0 else "W"
        ab = np.asarray(self.coefficients[key], dtype=float)
        return ab[:, 0] + ab[:, 1] * x


class CNNController:
    """Drive with a trained network.

    Args:
        model: a loaded :class:`~selfnav.model.Model`, a model directory, or an ``.onnx``
            file from ``selfnav export`` (then the backend is onnxruntime).
        output_bias: the paper's ``x`` (0 .. 0.25); ``None`` or 0 is plain argmax.
        bias_table: factor table for the output bias (SPEC section 8 by default).
        backend: ``numpy`` (no torch needed) or ``torch``.
        decision_rule: overrides a multi-label model's rule (``model.json``'s by default).
        max_invalid_fraction: refuse a scan with more ``NaN`` beams than this share;
            a dead lidar returns NaN everywhere and must not read as open space.
    """

    def __init__(
        self,
        model: Model | str | Path,
        output_bias: float | None = None,
        bias_table: OutputBiasTable | None = None,
        backend: str = "numpy",
        max_invalid_fraction: float = MAX_INVALID_FRACTION,
        decision_rule: DecisionRule | None = None,
    ) -> None:
        if not isinstance(model, Model) and str(model).endswith(".onnx"):
            from selfnav.model.onnx import OnnxNet

            onnx_net = OnnxNet(model)
            self.model: Model | None = None
            self.spec = onnx_net.spec
            rule = onnx_net.decision_rule
            backend = "onnx"
        else:
            self.model = model if isinstance(model, Model) else load_model(model)
            self.spec = self.model.spec
            rule = self.model.decision_rule
        self.decision_rule = decision_rule or rule
        spec = self.spec
        self.bias_table = bias_table or OutputBiasTable()
        top = self.bias_table.max_bias()
        if output_bias is not None and not (
            isinstance(output_bias, (int, float))
            and math.isfinite(output_bias)
            and 0 <= output_bias <= top
        ):
            raise ValueError(
                f"output_bias must be a number in 0..{top:g} (beyond it the bias table's "
                f"factors turn negative), got {output_bias!r}"
            )
        self.output_bias = float(output_bias or 0.0)
        self.max_invalid_fraction = float(max_invalid_fraction)
        self.lidar = LidarConfig(
            beams=spec.beams, max_range_m=spec.max_range_m, fov_deg=spec.fov_deg
        )
        self._column_deg = np.degrees(self.lidar.angles()[::DOWNSAMPLE_FACTOR])
        #: The whole decision in one compiled call (numpy backend only).
        self._fused: FusedDecider | None = None
        if backend == "onnx":
            self._outputs = onnx_net.outputs
        elif backend == "numpy" and self.model is not None:
            net = self.model.numpy_net()
            self._outputs = net.outputs
            table = [self.bias_table.coefficients[key] for key in SECTOR_ROWS]
            self._fused = FusedDecider(
                net.fused,
                spec.heads,
                self._column_deg,
                spec.max_range_m,
                spec.downsampling,
                self.max_invalid_fraction,
                self.output_bias,
                np.asarray(table, dtype=np.float64),
                self.decision_rule,
            )
        elif backend == "torch" and self.model is not None:
            self._outputs = self._torch_outputs()
        else:
            raise ValueError(f"unknown backend {backend!r}: expected 'numpy' or 'torch'")
        self.backend = backend

    def _torch_outputs(self):
        import torch

        from selfnav.model.torch_net import SelfNavCNN

        assert self.model is not None
        spec = self.model.spec
        nets = [
            SelfNavCNN.from_tensors(spec.network(), t)
            for t in spec.split_members(self.model.tensors)
        ]

        def run(images: NDArray) -> NDArray:
            with torch.no_grad():
                x = torch.from_numpy(np.asarray(images, dtype=np.uint8))
                single = x.ndim == 2
                x = x[None] if single else x
                z = nets[0](x)
                if len(nets) > 1:  # an ensemble: the mean of its members' logits
                    total = z.double()
                    for net in nets[1:]:
                        total = total + net(x)
                    z = (total / len(nets)).float()
                out = nets[0].head(z).numpy()
            return out[0] if single else out

        return run

    def image(self, ranges: ArrayLike, bearing_deg: float, goal_bearing_deg: float = 0.0):
        """The network's input for one scan (rows, 67) uint8, after checking the scan.

        The same pixels as :func:`selfnav.data.images.scan_to_image`, by the compiled
        pixel rules the per-decision path runs (:func:`selfnav.data.images.scan_pixels`).
        """
        r = self._checked(ranges, bearing_deg, goal_bearing_deg)
        spec = self.spec
        flat = np.zeros(1 + spec.rows * spec.width)
        scan_pixels(
            r,
            float(bearing_deg),
            float(goal_bearing_deg),
            self._column_deg,
            spec.max_range_m,
            spec.downsampling == "min",
            spec.rows,
            self.max_invalid_fraction,
            flat,
        )
        return flat[1:].astype(np.uint8).reshape(spec.rows, spec.width)

    def _checked(self, ranges: ArrayLike, bearing_deg: float, goal_bearing_deg: float):
        """One scan as float64 after the checks of :mod:`selfnav.readings` (which raise)."""
        check_bearings(bearing_deg, goal_bearing_deg)
        r = check_scan(ranges, self.lidar.beams, self.max_invalid_fraction)
        if r.ndim != 1:
            raise ValueError(f"ranges: expected one scan, got shape {r.shape}")
        return np.ascontiguousarray(r)

    def probabilities(
        self, ranges: ArrayLike, bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> NDArray[np.float64]:
        """The network's output for one scan: softmax (STRAIGHT, LEFT, RIGHT), or for a
        multi-label model the safety probabilities and progress values (6,)."""
        return np.asarray(
            self._outputs(self.image(ranges, bearing_deg, goal_bearing_deg)), dtype=float
        )

    @property
    def fused(self) -> FusedDecider | None:
        """The compiled decision (numpy backend; None on the others), for loops that
        drive whole runs in compiled code (:mod:`selfnav.evaluation.compiled_runs`)."""
        return self._fused

    def decide(
        self, ranges: NDArray[np.float64], bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        return self.choose(ranges, bearing_deg, goal_bearing_deg)

    def choose(
        self,
        ranges: NDArray[np.float64],
        bearing_deg: float,
        goal_bearing_deg: float = 0.0,
        allowed: NDArray[np.bool_] | None = None,
    ) -> Decision:
        """:meth:`decide` among the ``allowed`` moves only (3 booleans; all by default)."""
        if self._fused is not None:
            r = (
                self._checked(ranges, bearing_deg, goal_bearing_deg)
                if not (
                    type(ranges) is np.ndarray
                    and ranges.dtype == np.float64
                    and ranges.shape == (self.lidar.beams,)
                    and ranges.flags.c_contiguous
                )
                else ranges
            )
            k = self._fused.decide_one(r, bearing_deg, goal_bearing_deg, allowed)
            if k < 0:  # a scan the compiled checks refuse: raise the readable error
                self._checked(ranges, bearing_deg, goal_bearing_deg)
            return _DECISIONS[k]
        p = self.probabilities(ranges, bearing_deg, goal_bearing_deg)
        factors = None
        if self.output_bias:
            off = float(heading_offset_deg(bearing_deg, goal_bearing_deg))
            factors = self.bias_table.factors(off, self.output_bias)
        return _DECISIONS[int(self._pick(p[None], factors, allowed)[0])]

    def decide_many(
        self,
        ranges: NDArray[np.float64],
        bearings_deg: NDArray[np.float64],
        goal_bearings_deg: NDArray[np.float64],
    ) -> NDArray[np.int8]:
        """Decisions (1..3) for scans (n, beams) of n robots at once: each exactly what
        :meth:`decide` gives for its scan (one compiled call on the numpy backend)."""
        n = len(ranges)
        if self._fused is None:
            return np.array(
                [self.decide(ranges[i], bearings_deg[i], goal_bearings_deg[i]) for i in range(n)],
                dtype=np.int8,
            ).reshape(n)
        r = np.ascontiguousarray(ranges, dtype=np.float64)
        if r.shape != (n, self.lidar.beams):
            raise ValueError(f"ranges: expected shape (n, {self.lidar.beams}), got {r.shape}")
        k = self._fused.decide_many(r, bearings_deg, goal_bearings_deg)
        if k.min() < 0:  # a scan the compiled checks refuse: raise the readable error
            i = int(np.argmax(k < 0))
            self._checked(ranges[i], bearings_deg[i], goal_bearings_deg[i])
        return (k + 1).astype(np.int8)

    def _pick(self, outputs, factors=None, allowed=None) -> NDArray[np.int64]:
        if self.spec.heads == "multilabel":
            return self.decision_rule.choose(outputs, factors, allowed)
        p = np.asarray(outputs, dtype=float)
        if factors is not None:
            p = p * factors
        if allowed is not None:
            p = np.where(np.asarray(allowed, dtype=bool), p, -np.inf)
        return np.argmax(p, axis=-1)

    def decide_images(self, images: NDArray[np.uint8]) -> NDArray[np.int8]:
        """Decisions (1..3) for a batch of images (n, rows, 67): no output bias."""
        images = np.asarray(images)
        if images.ndim != 3:
            raise ModelError(f"expected a batch of images (n, rows, width), got {images.shape}")
        return (self._pick(self._outputs(images)) + 1).astype(np.int8)
