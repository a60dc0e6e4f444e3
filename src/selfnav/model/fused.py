"""The robot's per-decision path in single compiled calls: scan -> image -> CNN -> move.

A batch-1 numpy forward pass spends most of its time creating small arrays and
dispatching a dozen tiny operations; building the image and applying the decision
rule in numpy costs as much again. These kernels run the same arithmetic as
:class:`selfnav.model.numpy_net.NumpyCNN` - the same folded weights, in the same order
of layers - as plain loops over preallocated buffers, with float64 sums (rounding-level
differences from numpy's float32 products; the logits are rounded to float32 as
numpy's are). :class:`FusedForward` is one image's logits (an ensemble's: the mean of its
members', :meth:`FusedForward.mean_of`); :class:`FusedDecider` is a
whole decision (the pixel rules of :func:`selfnav.data.images.scan_pixels`, the
network, its head and the decision rule) for one scan or for a batch of scans from
different runs, with the same arithmetic per scan, so a batch decides exactly as one
call per scan does. Batches of images still go through numpy, where matrix products win.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.data.images import PIXELS_OK, scan_pixels
from selfnav.frames import SECTOR_HALF_WIDTH_DEG
from selfnav.model.spec import SAFETY_FLOOR, DecisionRule

#: Bias-table rows in the order the kernel reads them (see ``OutputBiasTable``).
SECTOR_ROWS = ("N", "E", "W", "S+", "S-")
#: ``head`` code of a multi-label model (0: the paper's softmax).
_MULTILABEL = 1
#: numpy's uint8 descriptor (any other, even an equal one, takes the converting path).
_UINT8 = np.dtype(np.uint8)


@njit(cache=True, nogil=True)
def _views(w, s, ints):  # pragma: no cover - compiled
    """Views of the packed weights and buffers, made once a call (a view made inside a
    loop costs reference counting at every iteration).

    ``ints`` = [rows, width, taps, c1, c2, c3, w1, w2, outputs, take1..., members] with
    ``take1`` tap-major (taps, rows*width); ``w`` holds k1 (taps, c1), b1 (c1, rows*width),
    k2 (3*c1, c2), b2, k3 (3*c2, c3), b3, fc (w2*c3, outputs) and its bias, row-major (an
    ensemble: one such block per member, one after the other); ``s`` the pixels
    (``flat``: slot 0 the padding, then the image row-major), the first layer's patches
    (taps, rows*width), the channels-first maps a1, m1, a2, m2, a3, the logits, 12 values
    of work space and an ensemble's sum of logits.
    """
    rows, width, taps, c1, c2, c3, w1, w2, outs = (
        ints[0], ints[1], ints[2], ints[3], ints[4], ints[5], ints[6], ints[7], ints[8]
    )  # fmt: skip
    n1 = rows * width
    e0 = taps * c1
    e1 = e0 + n1 * c1
    e2 = e1 + 3 * c1 * c2
    e3 = e2 + c2
    e4 = e3 + 3 * c2 * c3
    e5 = e4 + c3
    e6 = e5 + w2 * c3 * outs
    weights = (
        w[:e0].reshape((taps, c1)),
        w[e0:e1].reshape((c1, n1)),
        w[e1:e2].reshape((3 * c1, c2)),
        w[e2:e3],
        w[e3:e4].reshape((3 * c2, c3)),
        w[e4:e5],
        w[e5:e6].reshape((w2 * c3, outs)),
        w[e6 : e6 + outs],
    )
    f0 = 1 + n1
    fp = f0 + taps * n1
    f1 = fp + n1 * c1
    f2 = f1 + w1 * c1
    f3 = f2 + w1 * c2
    f4 = f3 + w2 * c2
    f5 = f4 + w2 * c3
    maps = (
        s[:f0],
        s[fp:f1].reshape((c1, n1)),
        s[f1:f2].reshape((c1, w1)),
        s[f2:f3].reshape((c2, w1)),
        s[f3:f4].reshape((c2, w2)),
        s[f4:f5].reshape((c3, w2)),
        s[f5 : f5 + outs],
        s[f5 + outs : f5 + outs + 12],
        s[f0:fp].reshape((taps, n1)),
        s[f5 + outs + 12 : f5 + 2 * outs + 12],
    )
    return weights, maps, ints[9 : 9 + n1 * taps].reshape((taps, n1))


def scratch_size(rows: int, width: int, taps: int, c1: int, c2: int, c3: int, outputs: int) -> int:
    """Values in the buffer :func:`_views` lays out for a network of this shape."""
    w1 = width // 2
    w2 = w1 // 2
    n1 = rows * width
    return 1 + n1 * (1 + taps + c1) + w1 * (c1 + c2) + w2 * (c2 + c3) + 2 * outputs + 12


@njit(cache=True, nogil=True)
def _logits(w, s, ints):  # pragma: no cover - compiled
    """The model's logits (into their slot of ``s``) for the pixels in ``s``'s ``flat``:
    its network's, or an ensemble's mean of its members' (float32 logits summed in
    member order in float64, divided, rounded to float32: numpy's arithmetic)."""
    members = ints[ints.shape[0] - 1]
    if members == 1:
        _network_logits(w, s, ints)
        return
    maps = _views(w, s, ints)[1]
    out, total = maps[6], maps[9]
    size = w.shape[0] // members
    for m in range(members):
        _network_logits(w[m * size : (m + 1) * size], s, ints)
        for k in range(out.shape[0]):
            total[k] = out[k] if m == 0 else total[k] + out[k]
    for k in range(out.shape[0]):
        out[k] = np.float32(total[k] / members)


@njit(cache=True, nogil=True)
def _network_logits(w, s, ints):  # pragma: no cover - compiled
    """One network's logits (into their slot of ``s``) for the pixels in ``s``'s ``flat``.

    Each sum runs in the order of :class:`NumpyCNN`'s products (the bias, then the
    kernel's rows in order), whatever the loop order. Loops are laid out for few memory
    round trips: a partial sum takes three or four of its terms at a time (in order, so
    the same roundings) before it is stored again, and the convolutions loop over
    positions innermost on channels-first maps (long loops vectorise; loops over a
    handful of channels pay their set-up at every position). Hence the shapes
    :class:`FusedForward` checks: taps, channels and outputs in whole groups.
    """
    weights, maps, take1 = _views(w, s, ints)
    k1, b1, k2, b2, k3, b3, fc, fcb = weights
    flat, a1, m1, a2, m2, a3, out = maps[0], maps[1], maps[2], maps[3], maps[4], maps[5], maps[6]
    patches = maps[8]
    rows, width = ints[0], ints[1]
    # Layer 1: im2col by the precomputed patch table (slot 0 of ``flat`` is the padding).
    flat[0] = 0.0
    taps, c1 = k1.shape
    n1 = rows * width
    for t in range(taps):
        for p in range(n1):
            patches[t, p] = flat[take1[t, p]]
    for o in range(c1):
        for p in range(n1):
            a1[o, p] = b1[o, p]
    for t in range(0, taps, 3):  # a kernel row (3 taps) at a time
        for o in range(c1):
            u0, u1, u2 = k1[t, o], k1[t + 1, o], k1[t + 2, o]
            for p in range(n1):
                a1[o, p] = (
                    a1[o, p] + patches[t, p] * u0 + patches[t + 1, p] * u1 + patches[t + 2, p] * u2
                )
    # Max pool over the rows (2x2 on a 2-row map, 1x2 on one row), then ReLU.
    w1 = m1.shape[1]
    for o in range(c1):
        for j in range(w1):
            best = max(a1[o, 2 * j], a1[o, 2 * j + 1])
            if rows == 2:
                best = max(best, a1[o, width + 2 * j])
                best = max(best, a1[o, width + 2 * j + 1])
            m1[o, j] = max(best, 0.0)
    _conv1x3(m1, k2, b2, a2)
    for o in range(a2.shape[0]):
        for j in range(m2.shape[1]):
            m2[o, j] = max(max(a2[o, 2 * j], a2[o, 2 * j + 1]), 0.0)
    _conv1x3(m2, k3, b3, a3)
    # Fully connected, on the ReLU of a3 in PyTorch's flattening order (position-major
    # here): three outputs at a time, their sums run side by side.
    c3, w2 = a3.shape
    for k0 in range(0, out.shape[0], 3):
        s0, s1, s2 = fcb[k0], fcb[k0 + 1], fcb[k0 + 2]
        for j in range(w2):
            for o in range(c3):
                v = max(a3[o, j], 0.0)
                base = j * c3 + o
                s0 += v * fc[base, k0]
                s1 += v * fc[base, k0 + 1]
                s2 += v * fc[base, k0 + 2]
        out[k0], out[k0 + 1], out[k0 + 2] = s0, s1, s2
    for k in range(out.shape[0]):  # float32 logits, as numpy's
        out[k] = np.float32(out[k])


@njit(cache=True, nogil=True)
def _conv1x3(a, kernel, bias, out):  # pragma: no cover - compiled
    """A 'same' 1x3 convolution of a channels-first map ``a`` (cin, w) into ``out``
    (cout, w): four input channels a pass over the positions."""
    cin, w = a.shape
    cout = out.shape[0]
    for o in range(cout):
        for j in range(w):
            out[o, j] = bias[o]
    for t in range(3):
        lo, hi = max(0, 1 - t), min(w, w + 1 - t)
        for i in range(0, cin, 4):
            row = t * cin + i
            for o in range(cout):
                u0, u1, u2, u3 = (
                    kernel[row, o],
                    kernel[row + 1, o],
                    kernel[row + 2, o],
                    kernel[row + 3, o],
                )
                for j in range(lo, hi):
                    src = j + t - 1
                    out[o, j] = (
                        out[o, j]
                        + a[i, src] * u0
                        + a[i + 1, src] * u1
                        + a[i + 2, src] * u2
                        + a[i + 3, src] * u3
                    )


@njit(cache=True, nogil=True)
def fused_logits(image, ints, w, s):  # pragma: no cover - compiled
    """Logits (a new float32 array) of one uint8 image ``(rows, width)``."""
    rows, width = image.shape
    for r in range(rows):
        for c in range(width):
            s[1 + r * width + c] = image[r, c]
    _logits(w, s, ints)
    logits = _views(w, s, ints)[1][6]
    out = np.empty(logits.shape[0], np.float32)
    for k in range(out.shape[0]):
        out[k] = logits[k]
    return out


@njit(cache=True, nogil=True)
def _argmax(v):  # pragma: no cover - compiled
    """``np.argmax`` of a short vector: the first maximum, the first NaN if any."""
    best = 0
    for i in range(v.shape[0]):
        if v[i] != v[i]:
            return i
        if v[i] > v[best]:
            best = i
    return best


@njit(cache=True, nogil=True)
def _factors(bearing, goal, table, x, out):  # pragma: no cover - compiled
    """``OutputBiasTable.factors`` for the heading offset of ``bearing`` from ``goal``."""
    off = 180.0 - (180.0 - (bearing - goal)) % 360.0
    if abs(off) <= SECTOR_HALF_WIDTH_DEG:
        key = 0
    elif abs(off) >= 180.0 - SECTOR_HALF_WIDTH_DEG:
        key = 3 if off > 0 else 4
    else:
        key = 1 if off > 0 else 2
    for m in range(3):
        out[m] = table[key, m, 0] + table[key, m, 1] * x


@njit(cache=True, nogil=True)
def _choose(logits, head, factors, biased, allowed, rule, work):  # pragma: no cover - compiled
    """The move index (0..2) the controller picks from its network's logits.

    Softmax head: argmax of ``softmax * factors``; multi-label head:
    :meth:`selfnav.model.spec.DecisionRule.choose` (``rule`` = its three thresholds) on
    ``[sigmoid(logits[:3]), logits[3:]]``. ``allowed`` rules moves out.
    """
    p = work[:3]
    if head == _MULTILABEL:
        for m in range(3):
            p[m] = 1.0 / (1.0 + math.exp(-logits[m]))
    else:
        top = max(logits[0], max(logits[1], logits[2]))
        total = 0.0
        for m in range(3):
            p[m] = math.exp(logits[m] - top)
            total += p[m]
        for m in range(3):
            p[m] = p[m] / total
    for m in range(3):
        if biased:
            p[m] = p[m] * factors[m]
        if not allowed[m]:
            p[m] = -math.inf
    if head != _MULTILABEL:
        return _argmax(p)
    threshold, progress_margin, safety_margin = rule[0], rule[1], rule[2]
    score = work[3:6]
    any_candidate = False
    for m in range(3):
        candidate = p[m] >= threshold
        any_candidate = any_candidate or candidate
        score[m] = logits[3 + m] if candidate else -math.inf
    if not any_candidate:
        return _safest(p, logits)
    best = _argmax(score)
    safer = work[6:9]
    for m in range(3):
        near = p[m] >= threshold and score[m] >= score[best] - progress_margin
        safer[m] = p[m] if near else -math.inf
    alt = _argmax(safer)
    return alt if safer[alt] > p[best] + safety_margin else best


@njit(cache=True, nogil=True)
def _safest(p, logits):  # pragma: no cover - compiled
    """:meth:`DecisionRule.choose` with no candidate: the safest move, safety below
    :data:`~selfnav.model.spec.SAFETY_FLOOR` counting as equal, the most progress
    breaking ties (a vetoed move, ``-inf``, stays out)."""
    top = max(_floored(p[0]), max(_floored(p[1]), _floored(p[2])))
    best = 0
    best_progress = -math.inf
    for m in range(3):
        if _floored(p[m]) >= top and logits[3 + m] > best_progress:
            best, best_progress = m, logits[3 + m]
    return best


@njit(cache=True, nogil=True)
def _floored(p):  # pragma: no cover - compiled
    """A safety probability raised to the floor (a veto's ``-inf`` stays)."""
    return max(p, SAFETY_FLOOR) if p > -math.inf else p


@njit(cache=True, nogil=True)
def decide_scan(ranges, bearing, goal, allowed, scene, ints, w, s):  # pragma: no cover
    """The move index 0..2 for one scan ``ranges`` (beams,) read at compass ``bearing``
    with goal bearing ``goal``, or ``-code`` for a scan :func:`scan_pixels` refuses.

    ``scene`` = [max_range_m, min downsampling (0/1), max_invalid_fraction, head (0
    softmax, 1 multi-label), output bias x, 3 rule thresholds, 30 bias-table entries,
    then each image column's beam angle]; ``allowed`` (3,) rules moves out.
    """
    rows = ints[0]
    maps = _views(w, s, ints)[1]
    flat, logits, work = maps[0], maps[6], maps[7]
    code = scan_pixels(
        ranges, bearing, goal, scene[38:], scene[0], scene[1] > 0, rows, scene[2], flat
    )
    if code != PIXELS_OK:
        return -code
    _logits(w, s, ints)
    x = scene[4]
    factors = work[9:12]
    if x != 0.0:
        _factors(bearing, goal, scene[8:38].reshape((5, 3, 2)), x, factors)
    return _choose(logits, int(scene[3]), factors, x != 0.0, allowed, scene[5:8], work)


@njit(cache=True, nogil=True)
def fused_decide(ranges, bearings, goals, allowed, scene, ints, w, s, choices):  # pragma: no cover
    """:func:`decide_scan` for scans ``ranges`` (n, beams) with ``bearings`` (n,),
    ``goals`` (n,) and ``allowed`` (n, 3) into ``choices``; after a refused scan the
    rest are not decided."""
    for i in range(ranges.shape[0]):
        choices[i] = decide_scan(ranges[i], bearings[i], goals[i], allowed[i], scene, ints, w, s)
        if choices[i] < 0:
            return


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
        k1, k2, k3, fcb = weights[0], weights[2], weights[4], weights[7]
        w1, w2 = pooled
        taps, c1, c2, c3 = k1.shape[0], k1.shape[1], k2.shape[1], k3.shape[1]
        n1 = rows * width
        if taps % 3 or c1 % 4 or c2 % 4 or fcb.shape[0] % 3:
            raise ValueError(
                f"the compiled forward pass needs taps in threes, channels in fours and "
                f"outputs in threes, got {taps} taps, {c1} and {c2} channels, "
                f"{fcb.shape[0]} outputs"
            )
        # The first layer's bias and patch table channels- and tap-major, as it loops.
        tables = list(weights)
        tables[1] = np.asarray(weights[1]).reshape(n1, c1).T
        # float32 weights held as float64 (exact), so the products vectorise unconverted.
        self.weights = np.concatenate(
            [np.asarray(a, np.float32).reshape(-1) for a in tables]
        ).astype(np.float64)
        dims = [rows, width, taps, c1, c2, c3, w1, w2, fcb.shape[0]]
        patches = np.asarray(take1).reshape(n1, taps).T.reshape(-1)
        self.ints = np.concatenate([dims, patches, [1]]).astype(np.int64)
        self.outputs = int(fcb.shape[0])
        self._size = scratch_size(rows, width, taps, c1, c2, c3, self.outputs)
        self._scratch = self.buffer()

    @classmethod
    def mean_of(cls, forwards: list[FusedForward]) -> FusedForward:
        """One forward pass whose logits are the mean of these networks' (one shape)."""
        first = forwards[0]
        if any(not np.array_equal(f.ints, first.ints) for f in forwards):
            raise ValueError("an ensemble's networks must all have one shape")
        out = copy.copy(first)
        out.weights = np.concatenate([f.weights for f in forwards])
        out.ints = first.ints.copy()
        out.ints[-1] = len(forwards)
        out._scratch = out.buffer()
        return out

    def __call__(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Logits of one image (a fresh array: callers may keep it)."""
        if image.dtype is not _UINT8 or not image.flags.c_contiguous:  # `is`: 4x quicker
            image = np.ascontiguousarray(image, dtype=np.uint8)
        return fused_logits(image, self.ints, self.weights, self._scratch)

    def buffer(self) -> NDArray[np.float64]:
        """A fresh scratch buffer (pixels, feature maps, logits) for another caller."""
        return np.zeros(self._size)


class FusedDecider:
    """Scan to move in one compiled call: what ``CNNController.decide`` runs on numpy.

    Args:
        forward: the network's :class:`FusedForward`.
        head: ``softmax`` or ``multilabel``.
        column_deg: beam angle of each image column, degrees.
        max_range_m, downsampling, max_invalid_fraction: the image and the checks.
        output_bias: the paper's ``x`` (0: none); ``table``: its (5, 3, 2) factor table
            in :data:`SECTOR_ROWS` order.
        rule: a multi-label model's decision rule.
    """

    def __init__(
        self,
        forward: FusedForward,
        head: str,
        column_deg: NDArray[np.float64],
        max_range_m: float,
        downsampling: str,
        max_invalid_fraction: float,
        output_bias: float,
        table: NDArray[np.float64],
        rule: DecisionRule,
    ) -> None:
        self._net = forward
        head_code = float(_MULTILABEL if head == "multilabel" else 0)
        thresholds = [rule.safe_threshold, rule.progress_margin_m, rule.safety_margin]
        images = [max_range_m, downsampling == "min", max_invalid_fraction]
        self._scene = np.concatenate(
            [images, [head_code, output_bias], thresholds, np.reshape(table, 30), column_deg]
        ).astype(np.float64)
        self._scratch = forward.buffer()
        self._one = np.empty(1, dtype=np.int64)
        self._angles = np.empty((2, 1))
        #: All moves allowed, for the largest batch so far (sliced for smaller ones).
        self._every = np.ones((1, 3), dtype=np.bool_)

    def decide_one(
        self,
        ranges: NDArray[np.float64],
        bearing_deg: float,
        goal_bearing_deg: float,
        allowed: NDArray[np.bool_] | None = None,
    ) -> int:
        """Move index 0..2 for one float64 scan (beams,), or ``-code`` if refused."""
        angles = self._angles
        angles[0, 0] = bearing_deg
        angles[1, 0] = goal_bearing_deg
        mask = self._every if allowed is None else np.asarray(allowed, np.bool_).reshape(1, 3)
        self._run(ranges.reshape(1, -1), angles[0], angles[1], mask, self._one)
        return int(self._one[0])

    def decide_many(
        self,
        ranges: NDArray[np.float64],
        bearings_deg: NDArray[np.float64],
        goal_bearings_deg: NDArray[np.float64],
    ) -> NDArray[np.int64]:
        """Move indices (n,) for float64 scans (n, beams); a refused scan's entry is
        ``-code`` and the entries after it are not decided (``-99``)."""
        n = len(ranges)
        if len(self._every) < n:
            self._every = np.ones((n, 3), dtype=np.bool_)
        choices = np.full(n, -99, dtype=np.int64)
        bearings = np.ascontiguousarray(bearings_deg, dtype=np.float64)
        goals = np.ascontiguousarray(goal_bearings_deg, dtype=np.float64)
        self._run(ranges, bearings, goals, self._every[:n], choices)
        return choices

    def kernel_args(self) -> tuple[NDArray, ...]:
        """``(scene, ints, weights, scratch)``: what :func:`decide_scan` takes after the
        scan, bearings and allowed moves, for loops compiled elsewhere (the scratch is
        this decider's: one caller at a time)."""
        net = self._net
        return self._scene, net.ints, net.weights, self._scratch

    def _run(self, ranges, bearings, goals, allowed, choices) -> None:
        net = self._net
        fused_decide(
            ranges,
            bearings,
            goals,
            allowed,
            self._scene,
            net.ints,
            net.weights,
            self._scratch,
            choices,
        )
