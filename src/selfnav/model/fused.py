"""One image through the CNN in a single compiled call: the robot's per-decision path.

A batch-1 numpy forward pass spends most of its time creating small arrays and
dispatching a dozen tiny operations. This kernel runs the same arithmetic as
:class:`selfnav.model.numpy_net.NumpyCNN` - the same folded weights, in the same
order of layers, in float32 - as plain loops over preallocated buffers, so a decision
costs a few microseconds. Batches still go through numpy, where matrix products win.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True, nogil=True)
def fused_logits(
    image,
    take1,
    k1,
    b1,
    k2,
    b2,
    k3,
    b3,
    fc,
    fcb,
    rows,
    width,
    flat,
    a1,
    m1,
    a2,
    m2,
    a3,
    out,
):  # pragma: no cover - compiled
    """Logits of one uint8 image ``(rows, width)`` into ``out``; the other arrays are
    the network's folded weights (see ``NumpyCNN``) and scratch buffers it owns."""
    # Layer 1: im2col by the precomputed patch table (slot 0 of ``flat`` is the padding).
    flat[0] = 0.0
    for r in range(rows):
        for c in range(width):
            flat[1 + r * width + c] = image[r, c]
    taps, c1 = k1.shape
    for p in range(rows * width):
        for o in range(c1):
            a1[p, o] = b1[p, o]
        for t in range(taps):
            v = flat[take1[p * taps + t]]
            if v != 0.0:
                for o in range(c1):
                    a1[p, o] += v * k1[t, o]
    # Max pool over the rows (2x2 on a 2-row map, 1x2 on one row), then ReLU.
    w1 = m1.shape[0]
    for j in range(w1):
        for o in range(c1):
            best = a1[2 * j, o]
            best = max(best, a1[2 * j + 1, o])
            if rows == 2:
                best = max(best, a1[width + 2 * j, o])
                best = max(best, a1[width + 2 * j + 1, o])
            m1[j, o] = max(best, 0.0)
    _conv1x3(m1, k2, b2, a2)
    w2 = m2.shape[0]
    c2 = a2.shape[1]
    for j in range(w2):
        for o in range(c2):
            m2[j, o] = max(max(a2[2 * j, o], a2[2 * j + 1, o]), 0.0)
    _conv1x3(m2, k3, b3, a3)
    c3 = a3.shape[1]
    for k in range(out.shape[0]):
        out[k] = fcb[k]
    for j in range(a3.shape[0]):
        for o in range(c3):
            v = max(a3[j, o], 0.0)
            if v != 0.0:
                base = j * c3 + o
                for k in range(out.shape[0]):
                    out[k] += v * fc[base, k]


@njit(cache=True, nogil=True)
def _conv1x3(a, kernel, bias, out):  # pragma: no cover - compiled
    """A 'same' 1x3 convolution on a channels-last map ``a`` (w, cin) into ``out``."""
    w, cin = a.shape
    cout = out.shape[1]
    for j in range(w):
        for o in range(cout):
            out[j, o] = bias[o]
        for t in range(3):
            src = j + t - 1
            if src < 0 or src >= w:
                continue
            for i in range(cin):
                v = a[src, i]
                if v != 0.0:
                    row = t * cin + i
                    for o in range(cout):
                        out[j, o] += v * kernel[row, o]


class FusedForward:
    """The compiled batch-1 forward pass of one :class:`NumpyCNN`, with its buffers."""

    def __init__(
        self,
        rows: int,
        width: int,
        pooled: tuple[int, int],
        weights: tuple[NDArray[np.float32], ...],
        take1: NDArray[np.int64],
    ) -> None:
        k1, b1, k2, b2, k3, b3, fc, fcb = (np.ascontiguousarray(w) for w in weights)
        self._weights = (take1.astype(np.int64), k1, b1, k2, b2, k3, b3, fc, fcb)
        self._rows, self._width = rows, width
        w1, w2 = pooled
        # float64 sums: at most rounding-level differences from numpy's float32 products.
        f64 = np.float64
        self._buffers = (
            np.zeros(1 + rows * width, f64),
            np.zeros((rows * width, k1.shape[1]), f64),
            np.zeros((w1, k1.shape[1]), f64),
            np.zeros((w1, k2.shape[1]), f64),
            np.zeros((w2, k2.shape[1]), f64),
            np.zeros((w2, k3.shape[1]), f64),
        )
        self._outputs = fcb.shape[0]

    def __call__(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Logits of one image (a fresh array: callers may keep it)."""
        out = np.empty(self._outputs, np.float64)
        fused_logits(
            np.ascontiguousarray(image, dtype=np.uint8),
            *self._weights,
            self._rows,
            self._width,
            *self._buffers,
            out,
        )
        return out.astype(np.float32)
