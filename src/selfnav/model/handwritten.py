"""A hand-written forward and backward pass of :class:`~selfnav.model.torch_net.SelfNavCNN`
for training (``engine="handwritten"`` of :mod:`selfnav.model.training`): the same
function and gradients as autograd's, in a few compiled loops.

Autograd runs this network as some forty small kernels a step, each with its own
dispatch and layout conversions, a full 3x3 convolution where a two-row or a 1x3
one does, and matrix products on skinny shapes (9 or 24 inputs, 8 or 16 outputs)
that run at a few GFLOP/s. Here each layer is one numba loop over *batch-last* maps,
``(rows, channels, width, n)``: every innermost loop runs over the n images of the
mini-batch (a convolution's over a whole map row, columns and images, at once),
elementwise, so it vectorises without reordering any sum; a channel's row is one
contiguous run (a layout with the channels next to the images put a map's columns
4 KB apart, on a few cache sets). A convolution skips the taps that meet its zero
padding and sums each channel's values for batch norm's mean while its outputs are
in cache; the kernel gradient takes four columns per load and store of its per-image
sums, two output channels and three column taps per load of its inputs; batch norm, max
pooling and ReLU are one pass each way (one more for the batch variance), the
pooling windows' argmax kept for the backward pass. Pooling comes before ReLU, as in
the module (the same values and gradients); the conv biases stay parameters (batch
norm cancels them in training, so their gradient is zero but for rounding). The
loops read and write the parameters and gradients in torch's layout, in place.

For the paper's softmax head a whole mini-batch is one compiled call,
:meth:`HandwrittenStep.train_batch`: the batch gathered from the centred images,
the forward pass, the softmax cross-entropy and its gradient, the backward pass;
no torch on the step's path. :class:`FlatSGD` is torch's SGD with momentum over one
flat buffer a network. A multi-label head keeps torch's loss between
:meth:`HandwrittenStep.forward` and :meth:`HandwrittenStep.backward`.

Determinism: every sum runs in an order these loops fix (a sum over the images is
per image lane first, then the lanes folded in halves), in float32, compiled without
``fastmath``, so neither fused multiply-adds nor reassociation come in: the same
values on any x86-64 CPU whatever its vector width, on one thread. The softmax
cross-entropy runs in float64 with an exponential and a logarithm written here
(basic IEEE operations in a fixed order, no libm whose last bits may differ by
version or CPU), its gradient rounded once to float32. The results differ from
autograd's in the last bits (other summation orders, another exponential), and
through SGD beyond them: a network trained this way is the same network up to
rounding, not bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from selfnav.model.spec import BN_EPS

# Compiled loops: excluded from coverage, which cannot see inside them. Maps are
# batch-last, (rows, channels, width, n): every innermost loop runs over the n images
# of the mini-batch, elementwise, so it vectorises without reordering any sum. They
# index elements directly: a view made inside a loop costs reference counting.


@njit(cache=True, nogil=True)
def _lane_sum(part, row):  # pragma: no cover - compiled
    """The sum of ``part[row]`` (destroyed) in a fixed order: halves folded onto halves."""
    h = part.shape[1]
    while h > 8 and h % 2 == 0:
        h //= 2
        for j in range(h):
            part[row, j] += part[row, j + h]
    s = np.float32(0.0)
    for j in range(h):
        s += part[row, j]
    return s


@njit(cache=True, nogil=True, inline="always")
def _add4(acc, w0, w1, w2, w3, v0, v1, v2, v3):  # pragma: no cover - compiled
    """``acc + w0 * v0 + w1 * v1 + w2 * v2 + w3 * v3`` summed left to right: the order
    of four ``+=`` in turn (the same bits), with one load and store of ``acc``."""
    return (((acc + w0 * v0) + w1 * v1) + w2 * v2) + w3 * v3


@njit(cache=True, nogil=True, inline="always")
def _tap_span(dc, span, n):  # pragma: no cover - compiled
    """The flat (column, image) range of a map row whose column tap dc stays inside it:
    a tap left of the first column or right of the last meets the zero padding."""
    return (n if dc == 0 else 0), (span - n if dc == 2 else span)


@njit(cache=True, nogil=True)
def _conv_forward(x, w, b, y, sums):  # pragma: no cover - compiled
    """'Same' convolution: x (rows, cin, width, n), w (cout, cin, kh, 3) -> y; cout even.

    Each tap runs over a whole map row at once, its columns and images one flat
    contiguous range (the taps that meet the zero padding left out); two output
    channels share each load, four input channels each load and store of an output;
    every output sums its terms in the order of one tap and channel at a time.
    ``sums`` (cout, n) gets each channel's per-image sum over the map, in row order
    (what batch norm's mean needs), while the row is in cache.
    """
    rows, cin, width, n = x.shape
    cout, _, kh, _ = w.shape
    ph = kh // 2
    c4 = cin - cin % 4
    span = width * n
    xf = x.reshape((rows, cin, span))
    yf = y.reshape((rows, cout, span))
    for o in range(cout):
        for j in range(n):
            sums[o, j] = 0.0
    for r in range(rows):
        for o in range(0, cout, 2):
            b0, b1 = b[o], b[o + 1]
            for t in range(span):
                yf[r, o, t] = b0
                yf[r, o + 1, t] = b1
            for dr in range(kh):
                rr = r + dr - ph
                if rr < 0 or rr >= rows:
                    continue
                for dc in range(3):
                    lo, hi = _tap_span(dc, span, n)
                    # Unsigned offsets: numba then checks no index for wraparound.
                    yo, xo, m = np.uint64(lo), np.uint64(lo + (dc - 1) * n), np.uint64(hi - lo)
                    for c in range(0, c4, 4):
                        p0, p1 = w[o, c, dr, dc], w[o, c + 1, dr, dc]
                        p2, p3 = w[o, c + 2, dr, dc], w[o, c + 3, dr, dc]
                        q0, q1 = w[o + 1, c, dr, dc], w[o + 1, c + 1, dr, dc]
                        q2, q3 = w[o + 1, c + 2, dr, dc], w[o + 1, c + 3, dr, dc]
                        for i in range(m):
                            v0, v1 = xf[rr, c, xo + i], xf[rr, c + 1, xo + i]
                            v2, v3 = xf[rr, c + 2, xo + i], xf[rr, c + 3, xo + i]
                            yf[r, o, yo + i] = _add4(
                                yf[r, o, yo + i], p0, p1, p2, p3, v0, v1, v2, v3
                            )
                            yf[r, o + 1, yo + i] = _add4(
                                yf[r, o + 1, yo + i], q0, q1, q2, q3, v0, v1, v2, v3
                            )
                    for c in range(c4, cin):
                        w0 = w[o, c, dr, dc]
                        w1 = w[o + 1, c, dr, dc]
                        for i in range(m):
                            v = xf[rr, c, xo + i]
                            yf[r, o, yo + i] += w0 * v
                            yf[r, o + 1, yo + i] += w1 * v
            for col in range(width):
                for j in range(n):
                    sums[o, j] += y[r, o, col, j]
                    sums[o + 1, j] += y[r, o + 1, col, j]


@njit(cache=True, nogil=True, inline="always")
def _wgrad_column(x, dy, part, r, rr, c, o, col, lo, hi):  # pragma: no cover - compiled
    """One output column's terms of :func:`_conv_weight_grad`, column taps lo..hi - 1."""
    n = x.shape[3]
    for dc in range(lo, hi):
        cc = col + dc - 1
        for j in range(n):
            v = x[rr, c, cc, j]
            part[dc, j] += v * dy[r, o, col, j]
            part[3 + dc, j] += v * dy[r, o + 1, col, j]


@njit(cache=True, nogil=True, inline="always")
def _add3(acc, w0, w1, w2, v0, v1, v2):  # pragma: no cover - compiled
    """``acc + w0 * v0 + w1 * v1 + w2 * v2`` summed left to right, as :func:`_add4`."""
    return ((acc + w0 * v0) + w1 * v1) + w2 * v2


@njit(cache=True, nogil=True, inline="always")
def _wgrad_block(x, dy, part, r, rr, c, o, col, edge):  # pragma: no cover - compiled
    """Output columns col..col + 3 of :func:`_conv_weight_grad`: four terms into each of
    the six sums per load and store, in the order of one at a time. ``edge`` 1: col is
    the first column (tap 0 meets the padding there), 2: col + 3 the last (tap 2 does)."""
    n = x.shape[3]
    for j in range(n):
        x0, x1 = x[rr, c, col, j], x[rr, c, col + 1, j]
        x2, x3 = x[rr, c, col + 2, j], x[rr, c, col + 3, j]
        a0, a1 = dy[r, o, col, j], dy[r, o, col + 1, j]
        a2, a3 = dy[r, o, col + 2, j], dy[r, o, col + 3, j]
        b0, b1 = dy[r, o + 1, col, j], dy[r, o + 1, col + 1, j]
        b2, b3 = dy[r, o + 1, col + 2, j], dy[r, o + 1, col + 3, j]
        if edge == 1:
            part[0, j] = _add3(part[0, j], x0, x1, x2, a1, a2, a3)
            part[3, j] = _add3(part[3, j], x0, x1, x2, b1, b2, b3)
        else:
            xm = x[rr, c, col - 1, j]
            part[0, j] = _add4(part[0, j], xm, x0, x1, x2, a0, a1, a2, a3)
            part[3, j] = _add4(part[3, j], xm, x0, x1, x2, b0, b1, b2, b3)
        part[1, j] = _add4(part[1, j], x0, x1, x2, x3, a0, a1, a2, a3)
        part[4, j] = _add4(part[4, j], x0, x1, x2, x3, b0, b1, b2, b3)
        if edge == 2:
            part[2, j] = _add3(part[2, j], x1, x2, x3, a0, a1, a2)
            part[5, j] = _add3(part[5, j], x1, x2, x3, b0, b1, b2)
        else:
            x4 = x[rr, c, col + 4, j]
            part[2, j] = _add4(part[2, j], x1, x2, x3, x4, a0, a1, a2, a3)
            part[5, j] = _add4(part[5, j], x1, x2, x3, x4, b0, b1, b2, b3)


@njit(cache=True, nogil=True)
def _conv_weight_grad(x, dy, dw, db, part):  # pragma: no cover - compiled
    """Gradients of the kernel dw (cout, cin, kh, 3) and bias db from dy (rows, cout, width, n).

    ``part`` (6, n) is work space: the per-image sums of two output channels' three
    column taps, which share each load of the input and of dy; each sum runs over the
    map in row order, a column at a time (taps that meet the padding skipped), four
    columns per load and store (on maps at least 8 wide: the first four, blocks of
    four, one column at a time, the last four).
    """
    rows, cin, width, n = x.shape
    kh = dw.shape[2]
    cout = dy.shape[1]
    ph = kh // 2
    last = width - 1
    right = width - 4  # the last block's first column
    middle = 4 + (width - 8) // 4 * 4  # blocks of four up to here, then columns one by one
    for o in range(0, cout, 2):  # outermost: the output channels' gradients stay in cache
        for dr in range(kh):
            for c in range(cin):
                for q in range(6):
                    for j in range(n):
                        part[q, j] = 0.0
                for r in range(rows):
                    rr = r + dr - ph
                    if rr < 0 or rr >= rows:
                        continue
                    if width < 8:
                        for col in range(width):
                            lo, hi = (1 if col == 0 else 0), (3 if col < last else 2)
                            _wgrad_column(x, dy, part, r, rr, c, o, col, lo, hi)
                        continue
                    _wgrad_block(x, dy, part, r, rr, c, o, 0, 1)
                    for col in range(4, middle, 4):
                        _wgrad_block(x, dy, part, r, rr, c, o, col, 0)
                    for col in range(middle, right):
                        _wgrad_column(x, dy, part, r, rr, c, o, col, 0, 3)
                    _wgrad_block(x, dy, part, r, rr, c, o, right, 2)
                for dc in range(3):
                    dw[o, c, dr, dc] = _lane_sum(part, dc)
                    dw[o + 1, c, dr, dc] = _lane_sum(part, 3 + dc)
    for o in range(cout):
        for j in range(n):
            part[0, j] = 0.0
        for r in range(rows):
            for col in range(width):
                for j in range(n):
                    part[0, j] += dy[r, o, col, j]
        db[o] = _lane_sum(part, 0)


@njit(cache=True, nogil=True)
def _conv_input_grad(dy, w, dx):  # pragma: no cover - compiled
    """Gradient of the input dx (rows, cin, width, n) from dy, w (cout, cin, kh, 3); cin even.

    As :func:`_conv_forward`, a tap over a whole row at once; four output channels'
    terms each load and store of dx, in the order of one tap and channel at a time.
    """
    rows, cin, width, n = dx.shape
    cout, _, kh, _ = w.shape
    ph = kh // 2
    o4 = cout - cout % 4
    span = width * n
    dyf = dy.reshape((rows, cout, span))
    dxf = dx.reshape((rows, cin, span))
    for rr in range(rows):
        for c in range(0, cin, 2):
            for t in range(span):
                dxf[rr, c, t] = 0.0
                dxf[rr, c + 1, t] = 0.0
            for dr in range(kh):
                r = rr - dr + ph
                if r < 0 or r >= rows:
                    continue
                for dc in range(3):
                    lo, hi = _tap_span(2 - dc, span, n)
                    xo, go, m = np.uint64(lo), np.uint64(lo + (1 - dc) * n), np.uint64(hi - lo)
                    for o in range(0, o4, 4):
                        p0, p1 = w[o, c, dr, dc], w[o + 1, c, dr, dc]
                        p2, p3 = w[o + 2, c, dr, dc], w[o + 3, c, dr, dc]
                        q0, q1 = w[o, c + 1, dr, dc], w[o + 1, c + 1, dr, dc]
                        q2, q3 = w[o + 2, c + 1, dr, dc], w[o + 3, c + 1, dr, dc]
                        for i in range(m):
                            g0, g1 = dyf[r, o, go + i], dyf[r, o + 1, go + i]
                            g2, g3 = dyf[r, o + 2, go + i], dyf[r, o + 3, go + i]
                            dxf[rr, c, xo + i] = _add4(
                                dxf[rr, c, xo + i], p0, p1, p2, p3, g0, g1, g2, g3
                            )
                            dxf[rr, c + 1, xo + i] = _add4(
                                dxf[rr, c + 1, xo + i], q0, q1, q2, q3, g0, g1, g2, g3
                            )
                    for o in range(o4, cout):
                        w0 = w[o, c, dr, dc]
                        w1 = w[o, c + 1, dr, dc]
                        for i in range(m):
                            g = dyf[r, o, go + i]
                            dxf[rr, c, xo + i] += w0 * g
                            dxf[rr, c + 1, xo + i] += w1 * g


@njit(cache=True, nogil=True)
def _bn_pool_relu(
    y,
    sums,
    gamma,
    beta,
    running_mean,
    running_var,
    momentum,
    training,
    xhat,
    stats,
    out,
    index,
    part,
):  # pragma: no cover - compiled
    """Batch norm of y (rows, c, width, n) per channel, max pool, ReLU: into out.

    ``sums`` (c, n, destroyed) holds each channel's per-image sums of y, from
    :func:`_conv_forward`. The pooling window is what fits out's shape (2x2, 1x2 or
    1x1: none), flooring as the module does; ``index`` gets each window's argmax as
    ``u * columns + v`` (the first of equal values), ``xhat`` the normalised values,
    ``stats`` the batch's [mean, biased variance, 1 / std] per channel; ``part`` is
    work space (2, n). In training the batch's statistics normalise, and the running
    mean and variance move towards its mean and unbiased variance by ``momentum``, as
    torch's batch norm does; otherwise the running ones normalise.
    """
    rows, c, width, n = y.shape
    ro, wo = out.shape[0], out.shape[2]
    pr = rows // ro
    pc = width // wo
    count = np.float32(rows * width * n)
    for k in range(c):
        if training:
            mean = _lane_sum(sums, k) / count
            for j in range(n):
                part[0, j] = 0.0
            for r in range(rows):
                for col in range(width):
                    for j in range(n):
                        d = y[r, k, col, j] - mean
                        part[0, j] += d * d
            var = _lane_sum(part, 0) / count
            keep = np.float32(1.0 - momentum)
            step = np.float32(momentum)
            running_mean[k] = keep * running_mean[k] + step * mean
            unbiased = var * (count / (count - np.float32(1.0)))
            running_var[k] = keep * running_var[k] + step * unbiased
        else:
            mean, var = running_mean[k], running_var[k]
        rstd = np.float32(1.0) / np.sqrt(var + np.float32(BN_EPS))
        stats[0, k] = mean
        stats[1, k] = var
        stats[2, k] = rstd
        g, bt = gamma[k], beta[k]
        for r in range(rows):  # the columns pooling drops: normalised for the backward pass
            for col in range(wo * pc, width):
                for j in range(n):
                    xhat[r, k, col, j] = (y[r, k, col, j] - mean) * rstd
        for a in range(ro):
            for b in range(wo):
                _pool_window(y, xhat, out, index, k, a, b, pr, pc, mean, rstd, g, bt)


@njit(cache=True, nogil=True, inline="always")
def _pool_window(
    y, xhat, out, index, k, a, b, pr, pc, mean, rstd, g, bt
):  # pragma: no cover - compiled
    """One pooling window of channel k for every image: normalise, keep the first maximum
    of the affine values (at or below zero: ReLU's zero), in one pass per window shape."""
    n = y.shape[3]
    r0, c0 = a * pr, b * pc
    zero = np.float32(0.0)
    if pr * pc == 1:
        for j in range(n):
            h = (y[r0, k, c0, j] - mean) * rstd
            xhat[r0, k, c0, j] = h
            out[a, k, b, j] = max(h * g + bt, zero)
            index[a, k, b, j] = 0
    elif pr == 1:
        for j in range(n):
            h0 = (y[r0, k, c0, j] - mean) * rstd
            h1 = (y[r0, k, c0 + 1, j] - mean) * rstd
            xhat[r0, k, c0, j] = h0
            xhat[r0, k, c0 + 1, j] = h1
            z0, z1 = h0 * g + bt, h1 * g + bt
            take = z1 > z0
            out[a, k, b, j] = max(z1 if take else z0, zero)
            index[a, k, b, j] = 1 if take else 0
    else:
        for j in range(n):
            h0 = (y[r0, k, c0, j] - mean) * rstd
            h1 = (y[r0, k, c0 + 1, j] - mean) * rstd
            h2 = (y[r0 + 1, k, c0, j] - mean) * rstd
            h3 = (y[r0 + 1, k, c0 + 1, j] - mean) * rstd
            xhat[r0, k, c0, j] = h0
            xhat[r0, k, c0 + 1, j] = h1
            xhat[r0 + 1, k, c0, j] = h2
            xhat[r0 + 1, k, c0 + 1, j] = h3
            z0, z1, z2, z3 = h0 * g + bt, h1 * g + bt, h2 * g + bt, h3 * g + bt
            t1 = z1 > z0
            best = z1 if t1 else z0
            which = 1 if t1 else 0
            t2 = z2 > best
            best = z2 if t2 else best
            which = 2 if t2 else which
            t3 = z3 > best
            best = z3 if t3 else best
            which = 3 if t3 else which
            out[a, k, b, j] = max(best, zero)
            index[a, k, b, j] = which


@njit(cache=True, nogil=True)
def _bn_pool_relu_grad(
    grad, out, index, xhat, rstd, gamma, dy, dgamma, dbeta, part
):  # pragma: no cover - compiled
    """Backward of :func:`_bn_pool_relu`: from grad (of out) to dy (of the conv's output)."""
    rows, c, width, n = xhat.shape
    ro, wo = out.shape[0], out.shape[2]
    pr = rows // ro
    pc = width // wo
    count = np.float32(rows * width * n)
    zero = np.float32(0.0)
    for k in range(c):
        for r in range(rows):  # the columns pooling drops get no gradient
            for col in range(wo * pc, width):
                for j in range(n):
                    dy[r, k, col, j] = zero
        for a in range(ro):
            for b in range(wo):
                for u in range(pr):
                    for v in range(pc):
                        t = np.int32(u * pc + v)
                        r, col = a * pr + u, b * pc + v
                        for j in range(n):
                            live = (out[a, k, b, j] > zero) & (index[a, k, b, j] == t)
                            dy[r, k, col, j] = grad[a, k, b, j] if live else zero
        for j in range(n):
            part[0, j] = 0.0
            part[1, j] = 0.0
        for r in range(rows):
            for col in range(width):
                for j in range(n):
                    d = dy[r, k, col, j]
                    part[0, j] += d
                    part[1, j] += d * xhat[r, k, col, j]
        db = _lane_sum(part, 0)
        dg = _lane_sum(part, 1)
        dbeta[k] = db
        dgamma[k] = dg
        mb = db / count
        mg = dg / count
        scale = gamma[k] * rstd[k]
        # d(loss)/dy in closed form: gamma / std * (dz - mean(dz) - xhat * mean(dz * xhat)).
        for r in range(rows):
            for col in range(width):
                for j in range(n):
                    dy[r, k, col, j] = (dy[r, k, col, j] - mb - xhat[r, k, col, j] * mg) * scale


@njit(cache=True, nogil=True)
def _fc_forward(a, w, b, logits):  # pragma: no cover - compiled
    """logits (k, n) of a (1, c, width, n) by the module's weight (k, c * width)."""
    _, c, width, n = a.shape
    for k in range(w.shape[0]):
        bk = b[k]
        for j in range(n):
            logits[k, j] = bk
        for col in range(width):
            for ch in range(c):
                wv = w[k, ch * width + col]
                for j in range(n):
                    logits[k, j] += wv * a[0, ch, col, j]


@njit(cache=True, nogil=True)
def _fc_grad(a, w, g, dw, db, da, part):  # pragma: no cover - compiled
    """Gradients of the fc weight (k, c * width), bias and input a (1, c, width, n); g (k, n)."""
    _, c, width, n = a.shape
    outs = w.shape[0]
    for k in range(outs):
        for j in range(n):
            part[0, j] = g[k, j]
        db[k] = _lane_sum(part, 0)
    for ch in range(c):
        for col in range(width):
            for j in range(n):
                da[0, ch, col, j] = 0.0
            for k in range(outs):
                wv = w[k, ch * width + col]
                for j in range(n):  # one pass for the weight's terms and the input's
                    gk = g[k, j]
                    part[0, j] = a[0, ch, col, j] * gk
                    da[0, ch, col, j] += wv * gk
                dw[k, ch * width + col] = _lane_sum(part, 0)


@njit(cache=True, nogil=True)
def _forward(x, net, maps, momentum, training):  # pragma: no cover - compiled
    """The three conv blocks and the fc layer on x (rows, 1, width, n) into maps' logits.

    ``net``: (conv weights, conv biases, gammas, betas, running means, running
    variances, fc weight, fc bias), a tuple of three per layer where it is per layer;
    ``maps``: :meth:`HandwrittenStep._buffers_for`'s tuple.
    """
    weights, biases, gammas, betas, means, variances, fc_w, fc_b = net
    ys, xhats, outs, indexes, stats, sums, _, part, logits, _, _ = maps
    for i in range(3):
        inp = x if i == 0 else outs[i - 1]
        _conv_forward(inp, weights[i], biases[i], ys[i], sums[i])
        _bn_pool_relu(
            ys[i], sums[i], gammas[i], betas[i], means[i], variances[i], momentum, training,
            xhats[i], stats[i], outs[i], indexes[i], part,
        )  # fmt: skip
    _fc_forward(outs[2], fc_w, fc_b, logits)


@njit(cache=True, nogil=True)
def _backward(x, net, maps, grads):  # pragma: no cover - compiled
    """Every parameter's gradient into ``grads`` (laid out as ``net``'s parameters) from
    maps' logit gradient, after :func:`_forward` in training mode; the conv outputs
    become their gradients."""
    weights, _, gammas, _, _, _, fc_w, _ = net
    ys, xhats, outs, indexes, stats, _, dxs, part, _, grad_logits, input_grad = maps
    d_weights, d_biases, d_gammas, d_betas, d_fc_w, d_fc_b = grads
    _fc_grad(outs[2], fc_w, grad_logits, d_fc_w, d_fc_b, input_grad, part)
    for i in range(2, -1, -1):
        grad = input_grad if i == 2 else dxs[i + 1]
        _bn_pool_relu_grad(
            grad, outs[i], indexes[i], xhats[i], stats[i][2], gammas[i], ys[i], d_gammas[i],
            d_betas[i], part,
        )  # fmt: skip
        inp = x if i == 0 else outs[i - 1]
        _conv_weight_grad(inp, ys[i], d_weights[i], d_biases[i], part)
        if i > 0:
            _conv_input_grad(ys[i], weights[i], dxs[i])


_LN2_HI = 6.93147180369123816490e-01  # ln 2 split so that k * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10


@njit(cache=True, nogil=True)
def _exp(t):  # pragma: no cover - compiled
    """exp(t) in float64 for t <= 0 by basic operations only: 2^k times a Taylor series
    on |r| <= ln 2 / 2 (relative error below 1e-15), the same bits on every CPU."""
    if t < -700.0:
        return 0.0
    k = math.floor(t / 0.6931471805599453 + 0.5)
    r = (t - k * _LN2_HI) - k * _LN2_LO
    term, s = 1.0, 1.0
    for i in range(1, 15):
        term = term * r / i
        s += term
    return math.ldexp(s, int(k))


@njit(cache=True, nogil=True)
def _log(s):  # pragma: no cover - compiled
    """log(s) in float64 for s >= 1 by basic operations only: e * ln 2 plus
    2 atanh((m - 1) / (m + 1)) of the mantissa m in [sqrt(1/2), sqrt(2))."""
    m, e = math.frexp(s)
    if m < 0.7071067811865476:
        m, e = m * 2.0, e - 1
    u = (m - 1.0) / (m + 1.0)
    u2, term, total = u * u, u, 0.0
    for i in range(1, 40, 2):
        total += term / i
        term *= u2
    return e * 0.6931471805599453 + 2.0 * total


@njit(cache=True, nogil=True)
def _softmax_cross_entropy(logits, labels, grad, with_grad):  # pragma: no cover - compiled
    """Summed cross-entropy (float64) of logits (k, n) against labels (n,), images right
    (the first largest logit is the label's), and with_grad: d(mean loss)/d(logits) in grad."""
    k, n = logits.shape
    total = 0.0
    right = 0
    e = np.empty(k)  # each class's exponential, computed once for the sum and the gradient
    for j in range(n):
        best = 0
        for c in range(1, k):
            if logits[c, j] > logits[best, j]:
                best = c
        top = np.float64(logits[best, j])
        s = 0.0
        for c in range(k):
            e[c] = _exp(np.float64(logits[c, j]) - top)
            s += e[c]
        label = labels[j]
        total += top + _log(s) - np.float64(logits[label, j])
        if best == label:
            right += 1
        if with_grad:
            for c in range(k):
                grad[c, j] = np.float32((e[c] / s - (1.0 if c == label else 0.0)) / n)
    return total, right


@njit(cache=True, nogil=True)
def _gather(images, labels, order, start, x, y):  # pragma: no cover - compiled
    """Images ``order[start : start + n]`` of (N, rows, width) into x (rows, 1, width, n),
    their labels into y."""
    rows, _, width, n = x.shape
    for j in range(n):
        i = order[start + j]
        y[j] = labels[i]
        for r in range(rows):
            for col in range(width):
                x[r, 0, col, j] = images[i, r, col]


@njit(cache=True, nogil=True)
def _train_batch(
    images, labels, order, start, net, maps, grads, x, y, momentum
):  # pragma: no cover - compiled
    """One softmax mini-batch: gather, forward, loss, backward; (summed loss, right)."""
    _gather(images, labels, order, start, x, y)
    _forward(x, net, maps, momentum, True)
    total, right = _softmax_cross_entropy(maps[8], y, maps[9], True)
    _backward(x, net, maps, grads)
    return total, right


@njit(cache=True, nogil=True)
def _evaluate_batch(images, labels, order, start, net, maps, x, y):  # pragma: no cover - compiled
    """Evaluation-mode loss (summed) and images right of ``order[start : start + n]``."""
    _gather(images, labels, order, start, x, y)
    _forward(x, net, maps, 0.0, False)
    return _softmax_cross_entropy(maps[8], y, maps[9], False)


@njit(cache=True, nogil=True)
def _sgd(p, g, buf, lr, momentum, weight_decay, first):  # pragma: no cover - compiled
    """torch's SGD with momentum and L2 on flat buffers: d = g + wd * p, buf = m * buf + d
    (buf = d on the first step), p -= lr * buf."""
    lr32, m32, wd32 = np.float32(lr), np.float32(momentum), np.float32(weight_decay)
    for j in range(p.shape[0]):
        d = g[j] + wd32 * p[j]
        b = d if first else m32 * buf[j] + d
        buf[j] = b
        p[j] -= lr32 * b


class HandwrittenStep:
    """One network's training step by the compiled loops.

    ``net`` is a :class:`~selfnav.model.torch_net.SelfNavCNN`. Its parameters are
    moved into one flat buffer (:attr:`values`; each parameter a view of it, so the
    module, its state dict and torch optimizers see them as before) and their
    gradients into another (:attr:`grads`, each parameter's ``.grad`` a view of it).
    :meth:`train_batch` does a softmax mini-batch in one call; :meth:`forward` and
    :meth:`backward` do the two passes around a loss computed elsewhere.
    """

    def __init__(self, net) -> None:
        import torch

        self.net = net
        bns = (net.bn1, net.bn2, net.bn3)
        self.convs = (net.conv1, net.conv2, net.conv3)
        self.momentum = float(bns[0].momentum)
        params = list(net.parameters())
        self.values = np.concatenate([p.detach().numpy().ravel() for p in params])
        self.grads = np.zeros_like(self.values)
        arrays: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # id(parameter) -> its arrays
        start = 0
        for p in params:
            end = start + p.numel()
            value = self.values[start:end].reshape(tuple(p.shape))
            grad = self.grads[start:end].reshape(tuple(p.shape))
            p.data = torch.from_numpy(value)
            p.grad = torch.from_numpy(grad)
            arrays[id(p)] = (value, grad)
            start = end

        def both(modules, name):
            pairs = [arrays[id(getattr(m, name))] for m in modules]
            return tuple(v for v, _ in pairs), tuple(g for _, g in pairs)

        (w, dw), (b, db) = both(self.convs, "weight"), both(self.convs, "bias")
        (gamma, dgamma), (beta, dbeta) = both(bns, "weight"), both(bns, "bias")
        (fc_w, d_fc_w), (fc_b, d_fc_b) = arrays[id(net.fc.weight)], arrays[id(net.fc.bias)]
        running = tuple(bn.running_mean.numpy() for bn in bns)
        variances = tuple(bn.running_var.numpy() for bn in bns)
        self._net = (w, b, gamma, beta, running, variances, fc_w, fc_b)
        self._grads = (dw, db, dgamma, dbeta, d_fc_w, d_fc_b)
        self._counters = tuple(bn.num_batches_tracked for bn in bns)
        self._buffers: dict[int, tuple] = {}

    def _buffers_for(self, n: int) -> tuple:
        """Per-layer maps for a mini-batch of n, made once per batch size, and the
        batch's input and label buffers."""
        if n not in self._buffers:
            spec = self.net.spec
            w1, w2 = spec.pooled_widths()
            shapes = [((spec.rows, spec.width), (1, w1)), ((1, w1), (1, w2)), ((1, w2), (1, w2))]
            layers = []
            for conv, ((rows, width), (ro, wo)) in zip(self.convs, shapes, strict=True):
                c = conv.out_channels
                layers.append(
                    (
                        np.empty((rows, c, width, n), np.float32),  # y, then its gradient
                        np.empty((rows, c, width, n), np.float32),  # xhat
                        np.empty((ro, c, wo, n), np.float32),  # out
                        np.empty((ro, c, wo, n), np.int32),  # pooling argmax
                        np.empty((3, c), np.float32),  # mean, variance, 1 / std
                        np.empty((c, n), np.float32),  # per-image sums for the mean
                        np.empty((rows, conv.in_channels, width, n), np.float32),  # dx
                    )
                )
            outputs = self.net.fc.out_features
            maps = (
                *(tuple(layer[i] for layer in layers) for i in range(7)),
                np.empty((6, n), np.float32),  # work space for the lane sums
                np.empty((outputs, n), np.float32),  # logits
                np.empty((outputs, n), np.float32),  # their gradient
                np.empty_like(layers[-1][2]),  # gradient of the last block's output
            )
            batch = (np.empty((spec.rows, 1, spec.width, n), np.float32), np.empty(n, np.int64))
            self._buffers[n] = (maps, batch)
        return self._buffers[n]

    def train_batch(
        self, images: np.ndarray, labels: np.ndarray, order: np.ndarray, start: int, n: int
    ) -> tuple[float, int]:
        """A softmax mini-batch, images ``order[start : start + n]`` of the centred
        float images (N, rows, width) and their int64 labels: the running statistics
        move and every gradient is set; returns (mean loss, images right)."""
        maps, (x, y) = self._buffers_for(n)
        total, right = _train_batch(
            images, labels, order, start, self._net, maps, self._grads, x, y, self.momentum
        )
        for counter in self._counters:
            counter.add_(1)
        return total / n, int(right)

    def evaluate(self, images: np.ndarray, labels: np.ndarray, batch: int) -> tuple[float, int]:
        """Evaluation-mode summed softmax loss and images right of a whole set, in batches."""
        order = np.arange(len(labels))
        total, right = 0.0, 0
        for start in range(0, len(labels), batch):
            n = min(batch, len(labels) - start)
            maps, (x, y) = self._buffers_for(n)
            loss, hits = _evaluate_batch(images, labels, order, start, self._net, maps, x, y)
            total += loss
            right += int(hits)
        return total, right

    def forward(self, centred, training: bool = True):
        """Logits (a torch tensor) of centred float images (n, rows, width).

        ``training=False``: evaluation mode (the running statistics normalise and
        stay as they are); :meth:`backward` needs a training-mode pass before it.
        """
        import torch

        images = centred.numpy()
        n, rows, width = images.shape
        maps, (x, _) = self._buffers_for(n)
        np.copyto(x, images.transpose(1, 2, 0).reshape(rows, 1, width, n))
        _forward(x, self._net, maps, self.momentum, training)
        if training:
            for counter in self._counters:
                counter.add_(1)
        return torch.from_numpy(maps[8].T.copy())

    def backward(self, grad_logits) -> None:
        """Set each parameter's ``.grad`` from d(loss)/d(logits) of the last forward pass."""
        g = grad_logits.numpy()
        maps, (x, _) = self._buffers_for(len(g))
        np.copyto(maps[9], g.T)
        _backward(x, self._net, maps, self._grads)


class FlatSGD:
    """torch's ``SGD(momentum, weight_decay)`` over a hand-written step's flat buffers:
    one compiled loop a step instead of a dozen tensor operations."""

    def __init__(
        self, step: HandwrittenStep, lr: float, momentum: float, weight_decay: float
    ) -> None:
        self._step = step
        self._buffer = np.zeros_like(step.values)
        self._settings = (lr, momentum, weight_decay)
        self._first = True

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Nothing to do: every backward pass overwrites every gradient."""

    def step(self) -> None:
        lr, momentum, weight_decay = self._settings
        s = self._step
        _sgd(s.values, s.grads, self._buffer, lr, momentum, weight_decay, self._first)
        self._first = False
