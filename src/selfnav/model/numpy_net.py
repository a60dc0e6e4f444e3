"""The CNN's forward pass in plain numpy: what a robot runs, with no PyTorch installed.

Batch norm is folded into the convolutions, and the input mean (MATLAB's
'zerocenter') into a per-pixel bias of the first layer, once at load time; the
forward pass is then three small matrix products on channels-last feature maps,
a few maxima and one more product; a single image goes through the same arithmetic in
one compiled call (:mod:`selfnav.model.fused`). It gives the same outputs as the PyTorch
network in evaluation mode, to float32 rounding. An ensemble (:class:`NumpyEnsemble`)
averages its members' logits.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from selfnav.model.fused import FusedForward
from selfnav.model.spec import BN_EPS, CHANNELS, ModelError, ModelSpec


def _fold(tensors: dict[str, NDArray], name: str) -> tuple[NDArray, NDArray]:
    """Conv weight (cout, cin, kh, 3) and bias with batch norm folded in."""
    w = tensors[f"conv{name}.weight"].astype(np.float64)
    b = tensors[f"conv{name}.bias"].astype(np.float64)
    gamma, beta = tensors[f"bn{name}.weight"], tensors[f"bn{name}.bias"]
    mean, var = tensors[f"bn{name}.running_mean"], tensors[f"bn{name}.running_var"]
    scale = gamma.astype(np.float64) / np.sqrt(var.astype(np.float64) + BN_EPS)
    return w * scale[:, None, None, None], (b - mean) * scale + beta


class NumpyCNN:
    """Inference for one model's tensors (PyTorch names and layouts, see ModelSpec)."""

    def __init__(self, spec: ModelSpec, tensors: dict[str, NDArray]) -> None:
        self.spec = spec
        rows, width = spec.rows, spec.width
        self._one = (rows, width)
        self._w1_, self._w2_ = spec.pooled_widths()
        c1, c2, c3 = CHANNELS
        # Layer 1: im2col over the zero-padded image; patch (kh, 3) flattened row-major.
        w1, b1 = _fold(tensors, "1")
        kh = w1.shape[2]
        pad_r = kh // 2
        self._pad_shape = (rows + 2 * pad_r, width + 2)
        r_idx, c_idx = np.meshgrid(np.arange(rows), np.arange(width), indexing="ij")
        dr, dc = np.meshgrid(np.arange(kh), np.arange(3), indexing="ij")
        flat = (r_idx[..., None, None] + dr) * self._pad_shape[1] + (c_idx[..., None, None] + dc)
        self._idx1 = flat.reshape(rows * width, kh * 3)
        # The same patches read straight from the image with a zero in front: slot 0 is
        # the padding, slot 1 + r * width + c is pixel (r, c).
        pr, pc = (flat // self._pad_shape[1]) - pad_r, (flat % self._pad_shape[1]) - 1
        inside = (pr >= 0) & (pr < rows) & (pc >= 0) & (pc < width)
        self._take1 = np.where(inside, 1 + pr * width + pc, 0).reshape(-1)
        self._k1 = w1.reshape(c1, kh * 3).T.astype(np.float32)
        # conv(x - mean) = conv(x) - conv(mean): a constant map, folded into the bias.
        mean_pad = np.zeros(self._pad_shape)
        mean_pad[pad_r : pad_r + rows, 1:-1] = tensors["input_mean"]
        mean_conv = mean_pad.reshape(-1)[self._idx1] @ w1.reshape(c1, kh * 3).T
        self._b1 = (b1[None, :] - mean_conv).astype(np.float32)  # (rows*width, c1)
        self._pad_r = pad_r
        # Layers 2 and 3: 1x3 convolutions on one-row maps, as (3*cin, cout) matrices.
        w2, b2 = _fold(tensors, "2")
        w3, b3 = _fold(tensors, "3")
        self._k2 = w2[:, :, 0, :].transpose(2, 1, 0).reshape(3 * c1, c2).astype(np.float32)
        self._k3 = w3[:, :, 0, :].transpose(2, 1, 0).reshape(3 * c2, c3).astype(np.float32)
        self._b2, self._b3 = b2.astype(np.float32), b3.astype(np.float32)
        # Fully connected: PyTorch flattens (C, H=1, W); we hold (W, C) channels-last.
        fc = tensors["fc.weight"].astype(np.float32).reshape(-1, c3, self._w1_ // 2)
        self._fc = fc.transpose(2, 1, 0).reshape(-1, fc.shape[0]).copy()
        self._fcb = tensors["fc.bias"].astype(np.float32)
        #: The compiled batch-1 forward pass (also what ``FusedDecider`` runs).
        self.fused = FusedForward(
            rows,
            width,
            (self._w1_, self._w1_ // 2),
            (self._k1, self._b1, self._k2, self._b2, self._k3, self._b3, self._fc, self._fcb),
            self._take1,
        )

    def logits(self, images: ArrayLike) -> NDArray[np.float32]:
        """Raw outputs (n, 3) for uint8 images (n, rows, width), or (3,) for one image."""
        if type(images) is np.ndarray and images.shape == self._one:
            return self.fused(images)  # one image: the compiled call
        x = np.asarray(images)
        rows, width = self.spec.rows, self.spec.width
        if x.shape == (rows, width):
            return self.fused(x)
        single = x.ndim == 2
        if single:
            x = x[None]
        if x.ndim != 3 or x.shape[1:] != (rows, width):
            raise ModelError(
                f"this is a {self.spec.image_type} model: it needs images of shape "
                f"(n, {rows}, {width}) or ({rows}, {width}), got {x.shape}"
            )
        n = x.shape[0]
        flat = np.zeros((n, 1 + rows * width), dtype=np.float32)
        flat[:, 1:] = x.reshape(n, -1)
        cols = flat.take(self._take1, axis=1).reshape(n, rows * width, -1)
        a = (cols @ self._k1 + self._b1).reshape(n, rows, width, -1)
        # Max pooling by maxima of strided views (far faster than .max over axes), and
        # ReLU after pooling: the two commute, and the pooled map is smaller.
        m = np.maximum(a[:, 0], a[:, 1]) if rows == 2 else a[:, 0]
        w1 = self._w1_
        m = np.maximum(m[:, 0 : 2 * w1 : 2], m[:, 1 : 2 * w1 : 2])
        np.maximum(m, 0, out=m)  # (n, 33, 8)
        m = self._conv1x3(m, self._k2, self._b2)
        w2 = w1 // 2
        m = np.maximum(m[:, 0 : 2 * w2 : 2], m[:, 1 : 2 * w2 : 2])
        np.maximum(m, 0, out=m)  # (n, 16, 16)
        m = self._conv1x3(m, self._k3, self._b3)
        np.maximum(m, 0, out=m)  # (n, 16, 32)
        out = m.reshape(n, -1) @ self._fc + self._fcb
        return out[0] if single else out

    @staticmethod
    def _conv1x3(a: NDArray, kernel: NDArray, bias: NDArray) -> NDArray:
        """A 'same' 1x3 convolution on channels-last maps (n, w, c), before its ReLU."""
        n, w, c = a.shape
        p = np.zeros((n, w + 2, c), dtype=np.float32)
        p[:, 1:-1] = a
        cols = np.concatenate((p[:, :-2], p[:, 1:-1], p[:, 2:]), axis=2)
        return cols @ kernel + bias

    def probabilities(self, images: ArrayLike) -> NDArray[np.float32]:
        """Softmax of the logits: the network's output as MATLAB's classify reports it."""
        z = self.logits(images)
        z = z - z.max(axis=-1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(axis=-1, keepdims=True)

    def outputs(self, images: ArrayLike) -> NDArray[np.float32]:
        """What the model's head puts out: softmax probabilities (n, 3) for the paper's
        head; ``[sigmoid(safety logits), progress]`` (n, 6) for a multi-label one."""
        if self.spec.heads == "softmax":
            return self.probabilities(images)
        z = self.logits(images)
        with np.errstate(over="ignore"):  # exp(-z) = inf for z < -88: safety 0, as it is
            safe = 1.0 / (1.0 + np.exp(-z[..., :3]))
        return np.concatenate((safe, z[..., 3:]), axis=-1).astype(np.float32)


class NumpyEnsemble(NumpyCNN):
    """An ensemble's inference (``spec.members`` > 1): the mean of its members' logits,
    summed in member order in float64 and rounded to float32, as the compiled pass does."""

    def __init__(self, spec: ModelSpec, tensors: dict[str, NDArray]) -> None:
        self.spec = spec
        self._one = (spec.rows, spec.width)
        self.members = [NumpyCNN(spec.network(), t) for t in spec.split_members(tensors)]
        self.fused = FusedForward.mean_of([m.fused for m in self.members])

    def logits(self, images: ArrayLike) -> NDArray[np.float32]:
        total = self.members[0].logits(images).astype(np.float64)
        for member in self.members[1:]:
            total = total + member.logits(images)
        return (total / len(self.members)).astype(np.float32)


def numpy_network(spec: ModelSpec, tensors: dict[str, NDArray]) -> NumpyCNN:
    """The torch-free forward pass of a model: one network or an ensemble."""
    return NumpyEnsemble(spec, tensors) if spec.members > 1 else NumpyCNN(spec, tensors)
