"""A hand-written forward and backward pass of :class:`~selfnav.model.torch_net.SelfNavCNN`
for training (``engine="handwritten"`` of :mod:`selfnav.model.training`): the same
function and gradients as autograd's, in a few compiled loops.

Autograd runs this network as some forty small kernels a step, each with its own
dispatch and layout conversions, a full 3x3 convolution where a two-row or a 1x3
one does, and matrix products on skinny shapes (9 or 24 inputs, 8 or 16 outputs)
that run at a few GFLOP/s. Here each layer is one numba loop over *batch-last* maps,
``(rows, width, channels, n)``: every innermost loop runs over the n images of the
mini-batch, elementwise, so it vectorises without reordering any sum; a
convolution skips the taps that meet its zero padding; batch norm, max pooling and
ReLU are one pass each way (two more for the batch statistics), the pooling
windows' argmax kept for the backward pass. Pooling comes before ReLU, as in the
module (the same values and gradients); the conv biases stay parameters (batch
norm cancels them in training, so their gradient is zero but for rounding).
:class:`FlatSGD` is torch's SGD with momentum over one flat buffer a network.

Determinism: every sum runs in an order these loops fix (a sum over the images is
per image lane first, then the lanes folded in halves), in float32, compiled without
``fastmath``, so neither fused multiply-adds nor reassociation come in: the same
values on any x86-64 CPU whatever its vector width, on one thread. The loss and its
gradient with respect to the logits stay torch's (pinned by
:mod:`selfnav.model.kernels`). The results differ from autograd's in the last bits
(other summation orders), and through SGD beyond them: a network trained this way
is the same network up to rounding, not bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from selfnav.model.spec import BN_EPS

# Compiled loops: excluded from coverage, which cannot see inside them. Maps are
# batch-last, (rows, width, channels, n): every innermost loop runs over the n images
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


@njit(cache=True, nogil=True)
def _conv_forward(x, w, b, y):  # pragma: no cover - compiled
    """'Same' convolution: x (rows, width, cin, n), w (kh, 3, cin, cout) -> y; cout even.

    Taps that meet the zero padding are skipped; two output channels share each load.
    """
    rows, width, cin, n = x.shape
    kh, _, _, cout = w.shape
    ph = kh // 2
    for r in range(rows):
        for col in range(width):
            for o in range(0, cout, 2):
                b0, b1 = b[o], b[o + 1]
                for j in range(n):
                    y[r, col, o, j] = b0
                    y[r, col, o + 1, j] = b1
                for dr in range(kh):
                    rr = r + dr - ph
                    if rr < 0 or rr >= rows:
                        continue
                    for dc in range(3):
                        cc = col + dc - 1
                        if cc < 0 or cc >= width:
                            continue
                        for c in range(cin):
                            w0 = w[dr, dc, c, o]
                            w1 = w[dr, dc, c, o + 1]
                            for j in range(n):
                                v = x[rr, cc, c, j]
                                y[r, col, o, j] += w0 * v
                                y[r, col, o + 1, j] += w1 * v


@njit(cache=True, nogil=True)
def _conv_weight_grad(x, dy, dw, db, part):  # pragma: no cover - compiled
    """Gradients of the kernel dw (kh, 3, cin, cout) and bias db from dy (rows, width, cout, n).

    ``part`` (2, n) is work space: two output channels' sums per image, which share
    each load of the input.
    """
    rows, width, cin, n = x.shape
    kh = dw.shape[0]
    cout = dy.shape[2]
    ph = kh // 2
    for o in range(0, cout, 2):  # outermost: the output channels' gradients stay in cache
        for dr in range(kh):
            for dc in range(3):
                for c in range(cin):
                    for j in range(n):
                        part[0, j] = 0.0
                        part[1, j] = 0.0
                    for r in range(rows):
                        rr = r + dr - ph
                        if rr < 0 or rr >= rows:
                            continue
                        for col in range(width):
                            cc = col + dc - 1
                            if cc < 0 or cc >= width:
                                continue
                            for j in range(n):
                                v = x[rr, cc, c, j]
                                part[0, j] += v * dy[r, col, o, j]
                                part[1, j] += v * dy[r, col, o + 1, j]
                    dw[dr, dc, c, o] = _lane_sum(part, 0)
                    dw[dr, dc, c, o + 1] = _lane_sum(part, 1)
    for o in range(cout):
        for j in range(n):
            part[0, j] = 0.0
        for r in range(rows):
            for col in range(width):
                for j in range(n):
                    part[0, j] += dy[r, col, o, j]
        db[o] = _lane_sum(part, 0)


@njit(cache=True, nogil=True)
def _conv_input_grad(dy, w, dx):  # pragma: no cover - compiled
    """Gradient of the input dx (rows, width, cin, n) from dy, w (kh, 3, cin, cout); cin even."""
    rows, width, cin, n = dx.shape
    kh, _, _, cout = w.shape
    ph = kh // 2
    for rr in range(rows):
        for cc in range(width):
            for c in range(0, cin, 2):
                for j in range(n):
                    dx[rr, cc, c, j] = 0.0
                    dx[rr, cc, c + 1, j] = 0.0
                for dr in range(kh):
                    r = rr - dr + ph
                    if r < 0 or r >= rows:
                        continue
                    for dc in range(3):
                        col = cc - dc + 1
                        if col < 0 or col >= width:
                            continue
                        for o in range(cout):
                            w0 = w[dr, dc, c, o]
                            w1 = w[dr, dc, c + 1, o]
                            for j in range(n):
                                g = dy[r, col, o, j]
                                dx[rr, cc, c, j] += w0 * g
                                dx[rr, cc, c + 1, j] += w1 * g


@njit(cache=True, nogil=True)
def _bn_pool_relu(
    y, gamma, beta, running_mean, running_var, momentum, training, xhat, stats, out, index, part
):  # pragma: no cover - compiled
    """Batch norm of y (rows, width, c, n) per channel, max pool, ReLU: into out.

    The pooling window is what fits out's shape (2x2, 1x2 or 1x1: none), flooring
    as the module does; ``index`` gets each window's argmax as ``u * columns + v``
    (the first of equal values), ``xhat`` the normalised values, ``stats`` the
    batch's [mean, biased variance, 1 / std] per channel; ``part`` is work space (2, n).
    In training the batch's statistics normalise, and the running mean and variance
    move towards its mean and unbiased variance by ``momentum``, as torch's batch
    norm does; otherwise the running ones normalise.
    """
    rows, width, c, n = y.shape
    ro, wo = out.shape[0], out.shape[1]
    pr = rows // ro
    pc = width // wo
    count = np.float32(rows * width * n)
    for k in range(c):
        if training:
            for j in range(n):
                part[0, j] = 0.0
            for r in range(rows):
                for col in range(width):
                    for j in range(n):
                        part[0, j] += y[r, col, k, j]
            mean = _lane_sum(part, 0) / count
            for j in range(n):
                part[0, j] = 0.0
            for r in range(rows):
                for col in range(width):
                    for j in range(n):
                        d = y[r, col, k, j] - mean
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
                    xhat[r, col, k, j] = (y[r, col, k, j] - mean) * rstd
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
            h = (y[r0, c0, k, j] - mean) * rstd
            xhat[r0, c0, k, j] = h
            out[a, b, k, j] = max(h * g + bt, zero)
            index[a, b, k, j] = 0
    elif pr == 1:
        for j in range(n):
            h0 = (y[r0, c0, k, j] - mean) * rstd
            h1 = (y[r0, c0 + 1, k, j] - mean) * rstd
            xhat[r0, c0, k, j] = h0
            xhat[r0, c0 + 1, k, j] = h1
            z0, z1 = h0 * g + bt, h1 * g + bt
            take = z1 > z0
            out[a, b, k, j] = max(z1 if take else z0, zero)
            index[a, b, k, j] = 1 if take else 0
    else:
        for j in range(n):
            h0 = (y[r0, c0, k, j] - mean) * rstd
            h1 = (y[r0, c0 + 1, k, j] - mean) * rstd
            h2 = (y[r0 + 1, c0, k, j] - mean) * rstd
            h3 = (y[r0 + 1, c0 + 1, k, j] - mean) * rstd
            xhat[r0, c0, k, j] = h0
            xhat[r0, c0 + 1, k, j] = h1
            xhat[r0 + 1, c0, k, j] = h2
            xhat[r0 + 1, c0 + 1, k, j] = h3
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
            out[a, b, k, j] = max(best, zero)
            index[a, b, k, j] = which


@njit(cache=True, nogil=True)
def _bn_pool_relu_grad(
    grad, out, index, xhat, rstd, gamma, dy, dgamma, dbeta, part
):  # pragma: no cover - compiled
    """Backward of :func:`_bn_pool_relu`: from grad (of out) to dy (of the conv's output)."""
    rows, width, c, n = xhat.shape
    ro, wo = out.shape[0], out.shape[1]
    pr = rows // ro
    pc = width // wo
    count = np.float32(rows * width * n)
    zero = np.float32(0.0)
    for k in range(c):
        for r in range(rows):  # the columns pooling drops get no gradient
            for col in range(wo * pc, width):
                for j in range(n):
                    dy[r, col, k, j] = zero
        for a in range(ro):
            for b in range(wo):
                for u in range(pr):
                    for v in range(pc):
                        t = np.int32(u * pc + v)
                        r, col = a * pr + u, b * pc + v
                        for j in range(n):
                            live = (out[a, b, k, j] > zero) & (index[a, b, k, j] == t)
                            dy[r, col, k, j] = grad[a, b, k, j] if live else zero
        for j in range(n):
            part[0, j] = 0.0
            part[1, j] = 0.0
        for r in range(rows):
            for col in range(width):
                for j in range(n):
                    d = dy[r, col, k, j]
                    part[0, j] += d
                    part[1, j] += d * xhat[r, col, k, j]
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
                    dy[r, col, k, j] = (dy[r, col, k, j] - mb - xhat[r, col, k, j] * mg) * scale


@njit(cache=True, nogil=True)
def _fc_forward(a, w, b, logits):  # pragma: no cover - compiled
    """logits (k, n) of a (1, width, c, n) by the module's weight (k, c * width)."""
    _, width, c, n = a.shape
    for k in range(w.shape[0]):
        bk = b[k]
        for j in range(n):
            logits[k, j] = bk
        for col in range(width):
            for ch in range(c):
                wv = w[k, ch * width + col]
                for j in range(n):
                    logits[k, j] += wv * a[0, col, ch, j]


@njit(cache=True, nogil=True)
def _fc_grad(a, w, g, dw, db, da, part):  # pragma: no cover - compiled
    """Gradients of the fc weight (k, c * width), bias and input a (1, width, c, n); g (k, n)."""
    _, width, c, n = a.shape
    outs = w.shape[0]
    for k in range(outs):
        for j in range(n):
            part[0, j] = g[k, j]
        db[k] = _lane_sum(part, 0)
    for col in range(width):
        for ch in range(c):
            for j in range(n):
                da[0, col, ch, j] = 0.0
            for k in range(outs):
                for j in range(n):
                    part[0, j] = a[0, col, ch, j] * g[k, j]
                dw[k, ch * width + col] = _lane_sum(part, 0)
                wv = w[k, ch * width + col]
                for j in range(n):
                    da[0, col, ch, j] += wv * g[k, j]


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
    """One network's training-mode forward pass, keeping what its backward pass needs.

    ``net`` is a :class:`~selfnav.model.torch_net.SelfNavCNN`. Its parameters are
    moved into one flat buffer (:attr:`values`; each parameter a view of it, so the
    module, its state dict and torch optimizers see them as before) and their
    gradients into another (:attr:`grads`). :meth:`forward` returns the logits and
    updates the running statistics as the module's training-mode forward does;
    :meth:`backward` takes the loss's gradient with respect to those logits and
    sets every parameter's ``.grad``, as ``loss.backward()`` through the module would.
    """

    def __init__(self, net) -> None:
        import torch

        spec = net.spec
        w1, w2 = spec.pooled_widths()
        self.net = net
        self.layers = [
            (net.conv1, net.bn1, (spec.rows, spec.width), (1, w1)),
            (net.conv2, net.bn2, (1, w1), (1, w2)),
            (net.conv3, net.bn3, (1, w2), (1, w2)),
        ]
        params = list(net.parameters())
        self.values = np.concatenate([p.detach().numpy().ravel() for p in params])
        self.grads = np.zeros_like(self.values)
        self._grad_tensors = []
        self._arrays: dict[int, np.ndarray] = {}  # id(parameter) -> its gradient's array
        start = 0
        for p in params:
            end = start + p.numel()
            p.data = torch.from_numpy(self.values[start:end]).view(p.shape)
            grad = self.grads[start:end].reshape(tuple(p.shape))
            self._grad_tensors.append((p, torch.from_numpy(grad)))
            self._arrays[id(p)] = grad
            start = end
        self._buffers: dict[int, list[dict[str, np.ndarray]]] = {}
        self._maps: list[dict[str, np.ndarray]] = []

    def _grad(self, param) -> np.ndarray:
        return self._arrays[id(param)]

    def _buffers_for(self, n: int) -> list[dict[str, np.ndarray]]:
        """Per-layer maps for a mini-batch of n, made once per batch size."""
        if n not in self._buffers:
            maps = []
            for conv, _, (rows, width), (ro, wo) in self.layers:
                c = conv.out_channels
                maps.append(
                    {
                        "y": np.empty((rows, width, c, n), np.float32),
                        "xhat": np.empty((rows, width, c, n), np.float32),
                        "out": np.empty((ro, wo, c, n), np.float32),
                        "index": np.empty((ro, wo, c, n), np.int32),
                        "stats": np.empty((3, c), np.float32),
                        "dx": np.empty((rows, width, conv.in_channels, n), np.float32),
                        "part": np.empty((2, n), np.float32),
                        "kernel_grad": np.empty(
                            (conv.kernel_size[0], 3, conv.in_channels, c), np.float32
                        ),
                    }
                )
            fc = self.net.fc
            maps.append(
                {
                    "logits": np.empty((fc.out_features, n), np.float32),
                    "grad": np.empty((fc.out_features, n), np.float32),
                    "input_grad": np.empty_like(maps[-1]["out"]),
                }
            )
            self._buffers[n] = maps
        return self._buffers[n]

    def forward(self, centred, training: bool = True):
        """Logits (a torch tensor) of centred float images (n, rows, width).

        ``training=False``: evaluation mode (the running statistics normalise and
        stay as they are), with nothing kept for a backward pass.
        """
        import torch

        images = centred.numpy()
        n, rows, width = images.shape
        x = np.ascontiguousarray(images.transpose(1, 2, 0)).reshape(rows, width, 1, n)
        maps = self._buffers_for(n)
        if training:
            self._maps = maps
        for (conv, bn, _, _), m in zip(self.layers, maps[:-1], strict=True):
            m["x"] = x
            _conv_forward(x, _kernel(conv), _array(conv.bias), m["y"])
            _bn_pool_relu(
                m["y"], _array(bn.weight), _array(bn.bias), bn.running_mean.numpy(),
                bn.running_var.numpy(), bn.momentum, training, m["xhat"], m["stats"],
                m["out"], m["index"], m["part"],
            )  # fmt: skip
            if training:
                bn.num_batches_tracked.add_(1)
            x = m["out"]
        fc = self.net.fc
        logits = maps[-1]["logits"]
        _fc_forward(x, _array(fc.weight), _array(fc.bias), logits)
        return torch.from_numpy(logits.T.copy())

    def backward(self, grad_logits) -> None:
        """Set each parameter's ``.grad`` from d(loss)/d(logits) of the last forward pass."""
        maps = self._maps
        fc = self.net.fc
        head = maps[-1]
        np.copyto(head["grad"], grad_logits.numpy().T)
        grad = head["input_grad"]
        _fc_grad(
            maps[-2]["out"], _array(fc.weight), head["grad"], self._grad(fc.weight),
            self._grad(fc.bias), grad, maps[0]["part"],
        )  # fmt: skip
        for i in range(len(self.layers) - 1, -1, -1):
            conv, bn, _, _ = self.layers[i]
            m = maps[i]
            dy = m["y"]  # the conv output is not needed any more: its gradient goes there
            _bn_pool_relu_grad(
                grad, m["out"], m["index"], m["xhat"], m["stats"][2], _array(bn.weight), dy,
                self._grad(bn.weight), self._grad(bn.bias), m["part"],
            )  # fmt: skip
            kernel_grad = m["kernel_grad"]
            _conv_weight_grad(m["x"], dy, kernel_grad, self._grad(conv.bias), m["part"])
            np.copyto(self._grad(conv.weight), kernel_grad.transpose(3, 2, 0, 1))
            if i > 0:
                _conv_input_grad(dy, _kernel(conv), m["dx"])
                grad = m["dx"]
        for p, g in self._grad_tensors:
            p.grad = g


class FlatSGD:
    """torch's ``SGD(momentum, weight_decay)`` over the flat buffers of hand-written steps:
    one compiled loop a network and step instead of a dozen tensor operations."""

    def __init__(
        self, steps: list[HandwrittenStep], lr: float, momentum: float, weight_decay: float
    ) -> None:
        self._steps = steps
        self._buffers = [np.zeros_like(s.values) for s in steps]
        self._settings = (lr, momentum, weight_decay)
        self._first = True

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Nothing to do: every backward pass overwrites every gradient."""

    def step(self) -> None:
        lr, momentum, weight_decay = self._settings
        for s, buf in zip(self._steps, self._buffers, strict=True):
            _sgd(s.values, s.grads, buf, lr, momentum, weight_decay, self._first)
        self._first = False


def _array(param) -> np.ndarray:
    """A parameter's values as a numpy array sharing its memory."""
    return param.detach().numpy()


def _kernel(conv) -> np.ndarray:
    """A conv weight (cout, cin, kh, 3) as the loops read it: (kh, 3, cin, cout)."""
    return np.ascontiguousarray(_array(conv.weight).transpose(2, 3, 1, 0))
