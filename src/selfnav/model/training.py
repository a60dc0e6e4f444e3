"""Training the CNN on a training set (SPEC section 7), and the curves of the paper's Figure A2.

The paper profile is MATLAB's ``trainingOptions('sgdm')`` as the paper used it:
learning rate 1e-4, 20 epochs, momentum 0.9, mini-batch 128, 25 % held out for
validation, and MATLAB's defaults the paper did not change: L2 regularisation
1e-4, the last partial mini-batch of each epoch dropped. We shuffle every epoch
(MATLAB's default is once) and validate once per epoch (MATLAB: every 50
iterations, which costs more than the training itself on 2 cores).

A multi-label network (``spec.heads == "multilabel"``) trains in the same loop
on a :class:`~selfnav.data.training_sets.LabelledSet`: binary cross-entropy on the three
safety logits plus a Huber loss on the progress (regret) of the safe moves; its
accuracy is the share of images on which the decision rule's pick is safe and
within ``tie_m`` of the best move's progress.

Determinism: ``torch.manual_seed(seed)``, ``torch.use_deterministic_algorithms``
(for autograd) and a fixed thread count, and the CPU kernels pinned by :mod:`selfnav.model.kernels`;
the same set, seed and threads give bit-identical weights, trained alone
(:func:`train`) or with a sweep (:func:`train_group`). PyTorch is imported only
when training runs.
"""

from __future__ import annotations

import contextlib
import csv
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from selfnav import atomic
from selfnav.data.training_sets import LabelledSet, TrainingSet
from selfnav.model.spec import ModelSpec

#: Largest SGD step size accepted; far beyond any that trains this network.
MAX_LEARNING_RATE = 10.0


@dataclass(frozen=True)
class TrainConfig:
    """How to train.

    Attributes:
        learning_rate: SGD step size.
        epochs: passes over the training part.
        momentum: SGD momentum.
        batch_size: images per mini-batch.
        validation_fraction: share of the set held out, 0..1 (exclusive of 1).
        weight_decay: L2 regularisation (MATLAB's default 1e-4).
        threads: torch intra-op threads; results are reproducible for a fixed count.
            One by default: this network's operations are so small that a second
            thread gains little, and on a shared machine OpenMP threads spinning at
            barriers made 2-thread training 5-10x slower than 1 thread.
        seed: initial weights, split and shuffling.
        optimizer: ``sgdm`` (the paper's, MATLAB's) or ``adam``.
        progress_weight: weight of a multi-label model's progress loss.
        tie_m: a multi-label pick within this of the best progress counts as right.
    """

    learning_rate: float = 1e-4
    epochs: int = 20
    momentum: float = 0.9
    batch_size: int = 128
    validation_fraction: float = 0.25
    weight_decay: float = 1e-4
    threads: int = 1
    seed: int = 0
    optimizer: str = "sgdm"
    progress_weight: float = 1.0
    tie_m: float = 0.05

    def __post_init__(self) -> None:
        if self.optimizer not in ("sgdm", "adam"):
            raise ValueError(f"optimizer must be 'sgdm' or 'adam', got {self.optimizer!r}")
        if not (0 < self.learning_rate <= MAX_LEARNING_RATE):
            raise ValueError(
                f"learning_rate must be in (0, {MAX_LEARNING_RATE:g}] (SGD diverges beyond), "
                f"got {self.learning_rate}"
            )
        if self.epochs <= 0 or self.batch_size <= 0 or self.threads <= 0:
            raise ValueError("epochs, batch_size and threads must be > 0")
        if not 0 <= self.momentum < 1:
            raise ValueError(f"momentum must be in [0, 1), got {self.momentum}")
        if not 0 <= self.validation_fraction < 1:
            raise ValueError(
                f"validation_fraction must be in [0, 1), got {self.validation_fraction}"
            )


#: Named profiles: ``paper`` (the default) and ``quick`` (smoke tests, demos).
PROFILES = {
    "paper": TrainConfig(),
    "quick": TrainConfig(learning_rate=1e-2, epochs=3, batch_size=64),
}


def profile(name: str, **overrides: Any) -> TrainConfig:
    """A named profile with some fields replaced (``None`` values are ignored)."""
    if name not in PROFILES:
        raise ValueError(
            f"unknown training profile {name!r}: expected one of {', '.join(PROFILES)}"
        )
    return replace(PROFILES[name], **{k: v for k, v in overrides.items() if v is not None})


@dataclass
class TrainResult:
    """What training produced: the tensors to save, the curves and a summary."""

    tensors: dict[str, np.ndarray]
    curves: list[dict[str, float | int | None]]
    summary: dict[str, Any]


class _Objective:
    """What the loop minimises and reports, for one kind of head."""

    def __init__(self, spec: ModelSpec, config: TrainConfig) -> None:
        import torch
        from torch import nn

        self.multilabel = spec.heads == "multilabel"
        self.config = config
        self._ce = nn.CrossEntropyLoss()
        self._bce = nn.BCEWithLogitsLoss()
        self._torch = torch

    def targets(self, data: TrainingSet | LabelledSet):
        torch = self._torch
        if not self.multilabel:
            if not isinstance(data, TrainingSet):
                raise ValueError("a softmax model trains on a TrainingSet (one label an image)")
            return torch.from_numpy(data.labels.astype(np.int64))
        if not isinstance(data, LabelledSet):
            raise ValueError("a multi-label model trains on a LabelledSet (branching labels)")
        known = ~np.isnan(data.regret_m)
        t = np.concatenate(
            [data.safe.astype(np.float32), np.nan_to_num(data.regret_m), known.astype(np.float32)],
            axis=1,
        )
        return torch.from_numpy(t.astype(np.float32))

    def loss(self, out, y):
        if not self.multilabel:
            return self._ce(out, y)
        torch = self._torch
        safety = self._bce(out[:, :3], y[:, :3])
        mask = y[:, 6:]
        huber = torch.nn.functional.huber_loss(out[:, 3:], y[:, 3:6], reduction="none", delta=0.5)
        progress = (huber * mask).sum() / mask.sum().clamp(min=1.0)
        return safety + self.config.progress_weight * progress

    def correct(self, out, y):
        """How many of the batch the network gets right, a 0-d tensor (no conversion)."""
        if not self.multilabel:
            return (out.argmax(1) == y).sum()
        torch = self._torch
        candidate = out[:, :3] > 0
        score = torch.where(candidate, out[:, 3:], torch.full_like(out[:, 3:], -1e9))
        pick = torch.where(candidate.any(1), score.argmax(1), out[:, :3].argmax(1))[:, None]
        safe = y[:, :3].gather(1, pick)[:, 0] > 0.5
        good = y[:, 3:6].gather(1, pick)[:, 0] >= -self.config.tie_m
        return (safe & good).sum()


#: How a training step computes its gradients: ``handwritten`` (compiled loops for this
#: network, :mod:`selfnav.model.handwritten`) or ``autograd`` (the module through torch).
ENGINES = ("handwritten", "autograd")
#: ``autograd`` keeps single-network training (``selfnav train``) bit for bit what it
#: was; ``handwritten``, which ``reproduce``'s sweeps use, trains the same networks up
#: to rounding, about 3x faster on one core (BENCHMARKS.md), with other last bits,
#: which SGD carries on.
DEFAULT_ENGINE = "autograd"


def train(
    data: TrainingSet | LabelledSet,
    spec: ModelSpec,
    config: TrainConfig | None = None,
    progress: bool = False,
    init: dict[str, np.ndarray] | None = None,
    engine: str = DEFAULT_ENGINE,
) -> TrainResult:
    """Train a fresh network on ``data``; returns weights, per-iteration curves and a summary.

    ``data`` is a :class:`TrainingSet` for the paper's softmax head, a
    :class:`LabelledSet` for a multi-label one (``spec.heads``). ``init``: start
    from these tensors (a model's, input mean included) instead of fresh weights.
    ``engine``: one of :data:`ENGINES`; each is deterministic, but they round
    differently, so they give different weights for one seed.
    """
    return train_group([data], spec, [config or TrainConfig()], progress, [init], engine)[0]


@dataclass
class _Member:
    """One network of a group, ready to train: its split, centred images and weights."""

    net: Any  # SelfNavCNN, holding the input mean
    x_train: Any  # centred float images, torch
    y_train: Any
    x_val: Any
    y_val: Any
    generator: Any  # torch.Generator for the per-epoch shuffles


def _member(
    data: TrainingSet | LabelledSet,
    spec: ModelSpec,
    config: TrainConfig,
    objective: _Objective,
    init: dict[str, np.ndarray] | None,
) -> _Member:
    """Split, centre and initialise one network exactly as training it alone does."""
    import torch

    from selfnav.model.torch_net import SelfNavCNN

    n = len(data)
    n_val = int(round(n * config.validation_fraction))
    torch.manual_seed(config.seed)
    order = np.random.default_rng(config.seed).permutation(n)
    val_idx, train_idx = order[:n_val], order[n_val:]
    # One uint8 tensor of the whole set, decoded once; centred once below.
    images = torch.from_numpy(np.ascontiguousarray(data.images))
    labels = objective.targets(data)
    net = SelfNavCNN(spec).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    with torch.no_grad():
        if init is not None:
            state = {k: torch.from_numpy(np.asarray(v, np.float32)) for k, v in init.items()}
            net.load_state_dict(state, strict=False)
        else:
            net.input_mean.copy_(images[train_idx].float().mean(dim=0))
    # Centre once instead of every batch: forward() would do the same subtraction.
    mean = net.input_mean
    return _Member(
        net,
        images[train_idx].float() - mean,
        labels[train_idx],
        images[val_idx].float() - mean,
        labels[val_idx],
        torch.Generator().manual_seed(config.seed),
    )


def _check_group(
    datas: list, spec: ModelSpec, configs: list[TrainConfig], inits: list | None
) -> None:
    """A group is one sweep: one configuration but the seed, one set size, the model's
    image shape, at least a mini-batch to train on."""
    if not datas or len(datas) != len(configs) or (inits is not None and len(inits) != len(datas)):
        raise ValueError(
            f"a group needs one config (and init) per set, got {len(datas)} sets, "
            f"{len(configs)} configs"
        )
    if len({replace(c, seed=0) for c in configs}) > 1:
        raise ValueError("networks trained as a group must share every training setting but seed")
    sizes = sorted({len(d) for d in datas})
    if len(sizes) > 1:
        raise ValueError(f"networks trained as a group need sets of one size, got sizes {sizes}")
    for data in datas:  # before any network trains
        if data.images.shape[1:] != (spec.rows, spec.width):
            raise ValueError(
                f"training images have shape {data.images.shape[1:]}, "
                f"but the model is {spec.image_type}"
            )
    n_train = len(datas[0]) - int(round(len(datas[0]) * configs[0].validation_fraction))
    if n_train < configs[0].batch_size:
        raise ValueError(
            f"{n_train} training images is less than one mini-batch of {configs[0].batch_size}"
        )


@contextlib.contextmanager
def _torch_settings(threads: int, deterministic: bool):
    """Fixed threads and, with ``deterministic``, deterministic kernels; restored afterwards.

    Autograd needs the deterministic flag. The hand-written engine runs in torch only
    elementwise ops, a mean and the initialisation, deterministic on the CPU with or
    without it, so it goes without: the flag imports ``torch._inductor`` (with
    ``torch._dynamo`` and sympy), seconds of CPU in every process that trains.
    ``fill_uninitialized_memory`` (on by default with deterministic algorithms)
    writes NaN into every new tensor before a kernel overwrites it: it changes
    no result and cost 13 % of a training step here, so it is off.
    """
    import torch

    previous_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        if not deterministic:
            yield
            return
        import torch.utils.deterministic as det

        previous = (
            torch.are_deterministic_algorithms_enabled(),
            det.fill_uninitialized_memory,  # type: ignore[attr-defined]
        )
        torch.use_deterministic_algorithms(True)
        det.fill_uninitialized_memory = False  # type: ignore[attr-defined]
        try:
            yield
        finally:
            torch.use_deterministic_algorithms(previous[0])
            det.fill_uninitialized_memory = previous[1]  # type: ignore[attr-defined]
    finally:
        torch.set_num_threads(previous_threads)


def train_group(
    datas: list[TrainingSet | LabelledSet],
    spec: ModelSpec,
    configs: list[TrainConfig],
    progress: bool = False,
    inits: list[dict[str, np.ndarray] | None] | None = None,
    engine: str = DEFAULT_ENGINE,
) -> list[TrainResult]:
    """Train one network per set in one process (a sweep), one result each.

    Network ``i`` gets ``datas[i]``, ``configs[i]`` (which may differ only in the
    seed) and ``inits[i]``, and the split, initial weights, shuffles and kernels
    it would get alone, so each ends with the weights :func:`train` gives it (with the
    same ``engine``), bit for bit. The networks train one after another, each through
    all its epochs, its split and step made when its turn comes: nothing of one
    network is in cache or memory while another trains, so a group costs what its
    networks cost alone (taking turns per epoch, or stepping in lockstep, made the
    compiled engine's maps leave the cache between steps and held every network's
    centred images at once).
    """
    from tqdm.auto import tqdm

    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    _check_group(datas, spec, configs, inits)
    config = configs[0]
    size = len(datas)
    objective = _Objective(spec, config)
    n_val = int(round(len(datas[0]) * config.validation_fraction))  # as _member splits
    n_train = len(datas[0]) - n_val
    per_epoch = n_train // config.batch_size
    results = []
    with _torch_settings(config.threads, deterministic=engine == "autograd"):
        started = time.perf_counter()
        bar = tqdm(
            total=per_epoch * config.epochs * size,
            desc="training" if size == 1 else f"training {size} networks",
            unit="it",
            disable=not progress,
            mininterval=0.5,
        )
        for g, (d, c, init) in enumerate(zip(datas, configs, inits or [None] * size, strict=True)):
            member = _member(d, spec, c, objective, init)
            step = _step(member, engine, objective)
            which = "" if size == 1 else f" of network {g} (seed {c.seed})"
            opt = _optimizer(step, config)
            curves = _train_member(member, step, opt, engine == "autograd", config, which, bar)
            results.append((member.net.eval().tensors(), curves))
            del member, step, opt
        bar.close()
        elapsed = time.perf_counter() - started
    return [
        TrainResult(t, curves, _summary(cfg, curves, n_train, n_val, per_epoch, elapsed, size))
        for (t, curves), cfg in zip(results, configs, strict=True)
    ]


def _train_member(
    member: _Member,
    step: _AutogradStep,
    opt,
    zero_grads: bool,
    config: TrainConfig,
    which: str,
    bar,
) -> list[dict[str, float | int | None]]:
    """One network through all its epochs, validated after each; its curves.

    ``zero_grads``: clear the gradients before each step (autograd accumulates them; a
    hand-written step overwrites them in the buffers its parameters' ``.grad`` view)."""
    import torch

    n_train, n_val = len(member.y_train), len(member.y_val)
    per_epoch = n_train // config.batch_size
    curves: list[dict[str, float | int | None]] = []
    for epoch in range(1, config.epochs + 1):
        member.net.train()
        order = step.order(torch.randperm(n_train, generator=member.generator))
        # Per-iteration figures stay as the step gives them until the epoch ends.
        seen: list[tuple[Any, Any]] = []
        for b in range(per_epoch):
            if zero_grads:
                opt.zero_grad(set_to_none=True)
            seen.append(step.train_batch(order, b * config.batch_size, config.batch_size))
            opt.step()
            bar.update(1)
        _record_epoch(curves, epoch, step.figures(seen), config, which)
        if n_val:
            member.net.eval()
            with torch.no_grad():
                val_loss, val_right = step.evaluate()
            member.net.train()
            curves[-1]["val_loss"] = val_loss / n_val
            curves[-1]["val_accuracy"] = val_right / n_val
            bar.set_postfix(epoch=epoch, val_acc=f"{curves[-1]['val_accuracy']:.3f}")
    return curves


class _AutogradStep:
    """The module's own forward pass and ``loss.backward()``."""

    #: Images a validation forward pass takes at once.
    eval_batch = 8192

    def __init__(self, member: _Member, objective: _Objective) -> None:
        self.member, self.objective = member, objective

    def forward(self, centred):
        """The network's logits for centred images (its mode: the caller's)."""
        return self.member.net.forward_centred(centred)

    def order(self, perm):
        """An epoch's shuffle as :meth:`train_batch` takes it."""
        return perm

    def train_batch(self, order, start: int, n: int):
        """Forward, loss and gradients of one mini-batch: (loss, images right), 0-d tensors."""
        m = self.member
        idx = order[start : start + n]
        out = self.forward(m.x_train[idx])
        y = m.y_train[idx]
        loss = self.objective.loss(out, y)
        self.backward(loss, out)
        return loss.detach(), self.objective.correct(out.detach(), y)

    def backward(self, loss, out) -> None:
        loss.backward()

    @staticmethod
    def figures(seen: list) -> tuple[list[float], list[int]]:
        """An epoch's per-iteration (loss, right) as numbers, converted at once."""
        import torch

        losses, right = zip(*seen, strict=True)
        return torch.stack(losses).tolist(), torch.stack(right).tolist()

    def evaluate(self) -> tuple[float, int]:
        """Summed validation loss and images right, in evaluation mode (the caller's)."""
        m, total, right, batch = self.member, 0.0, 0, self.eval_batch
        for i in range(0, len(m.y_val), batch):
            out, y = self.forward(m.x_val[i : i + batch]), m.y_val[i : i + batch]
            total += float(self.objective.loss(out, y)) * len(out)
            right += int(self.objective.correct(out, y))
        return total, right


class _HandwrittenStep(_AutogradStep):
    """:class:`~selfnav.model.handwritten.HandwrittenStep` behind a leaf tensor of logits:
    autograd takes the loss (a multi-label head's) back to the logits, the compiled
    loops the rest of the way."""

    #: Images a validation forward pass takes at once: its maps stay in cache.
    eval_batch = 512

    def __init__(self, member: _Member, objective: _Objective) -> None:
        from selfnav.model.handwritten import HandwrittenStep

        super().__init__(member, objective)
        self.step = HandwrittenStep(member.net)

    def forward(self, centred):
        training = self.member.net.training
        out = self.step.forward(centred, training)
        return out.requires_grad_() if training else out

    def backward(self, loss, out) -> None:
        loss.backward()
        self.step.backward(out.grad)


class _CompiledStep(_HandwrittenStep):
    """A softmax head's mini-batch in one compiled call, the loss too: no torch per step."""

    def __init__(self, member: _Member, objective: _Objective) -> None:
        super().__init__(member, objective)
        self._train = (member.x_train.numpy(), member.y_train.numpy())
        self._val = (member.x_val.numpy(), member.y_val.numpy())

    def order(self, perm):
        return perm.numpy()

    def train_batch(self, order, start: int, n: int) -> tuple[float, int]:
        loss, right = self.step.train_batch(*self._train, order, start, n)
        return float(np.float32(loss)), right

    @staticmethod
    def figures(seen: list) -> tuple[list[float], list[int]]:
        losses, right = zip(*seen, strict=True)
        return list(losses), list(right)

    def evaluate(self) -> tuple[float, int]:
        return self.step.evaluate(*self._val, self.eval_batch)


def _step(member: _Member, engine: str, objective: _Objective) -> _AutogradStep:
    """One network's training step for ``engine``."""
    if engine == "autograd":
        return _AutogradStep(member, objective)
    if objective.multilabel:
        return _HandwrittenStep(member, objective)
    return _CompiledStep(member, objective)


def _record_epoch(
    curves: list[dict[str, float | int | None]],
    epoch: int,
    figures: tuple[list[float], list[int]],
    config: TrainConfig,
    which: str,
) -> None:
    """Append one epoch's per-iteration rows to a network's curves; refuse a diverged loss.

    ``figures``: the epoch's per-iteration losses and images right; ``which`` names the
    network in a group's error."""
    start = len(curves)
    losses, rights = figures
    for i, (loss, right) in enumerate(zip(losses, rights, strict=True)):
        iteration = start + i + 1
        if not math.isfinite(loss):
            raise ValueError(
                f"training diverged: the loss{which} is {loss} at iteration "
                f"{iteration}; lower the learning rate ({config.learning_rate:g})"
            )
        curves.append(
            {
                "iteration": iteration,
                "epoch": epoch,
                "train_loss": loss,
                "train_accuracy": right / config.batch_size,
                "val_loss": None,
                "val_accuracy": None,
            }
        )


def _optimizer(step: _AutogradStep, config: TrainConfig):
    """One network's optimizer (its updates are per element): for a hand-written step
    and SGD, over its flat buffers in one compiled loop
    (:class:`~selfnav.model.handwritten.FlatSGD`)."""
    import torch

    params = list(step.member.net.parameters())
    if isinstance(step, _HandwrittenStep) and config.optimizer == "sgdm":
        from selfnav.model.handwritten import FlatSGD

        return FlatSGD(step.step, config.learning_rate, config.momentum, config.weight_decay)
    if config.optimizer == "adam":
        return torch.optim.Adam(params, lr=config.learning_rate, weight_decay=config.weight_decay)
    return torch.optim.SGD(
        params,
        lr=config.learning_rate,
        momentum=config.momentum,
        weight_decay=config.weight_decay,
        foreach=True,
    )


def _summary(
    config: TrainConfig,
    curves: list[dict],
    n_train: int,
    n_val: int,
    per_epoch: int,
    elapsed: float,
    group: int,
) -> dict[str, Any]:
    last_val = [c for c in curves if c["val_accuracy"] is not None]
    tail = curves[-per_epoch:]
    summary = {
        "config": asdict(config),
        "train_images": int(n_train),
        "validation_images": int(n_val),
        "iterations": len(curves),
        "seconds": round(elapsed, 2),
        "final_train_accuracy": float(np.mean([c["train_accuracy"] for c in tail])),
        "final_train_loss": float(np.mean([c["train_loss"] for c in tail])),
        "final_val_accuracy": last_val[-1]["val_accuracy"] if last_val else None,
        "final_val_loss": last_val[-1]["val_loss"] if last_val else None,
    }
    if group > 1:
        # ``seconds`` is the whole group's; this is its share per network.
        summary["group_size"] = group
        summary["seconds_per_network"] = round(elapsed / group, 2)
    return summary


CURVE_FIELDS = ("iteration", "epoch", "train_loss", "train_accuracy", "val_loss", "val_accuracy")


def write_curves_csv(curves: list[dict], path: str | Path) -> Path:
    """Per-iteration training loss/accuracy and per-epoch validation, one row per iteration."""
    path = Path(path)
    with atomic.atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_FIELDS)
        w.writeheader()
        for row in curves:
            w.writerow({k: ("" if row[k] is None else row[k]) for k in CURVE_FIELDS})
    return path


def read_curves_csv(path: str | Path) -> list[dict]:
    """Curves written by :func:`write_curves_csv`, blanks as ``None``."""
    with Path(path).open() as f:
        return [
            {k: (None if v == "" else float(v)) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


def train_and_save(
    data: TrainingSet | LabelledSet,
    spec: ModelSpec,
    out: str | Path,
    config: TrainConfig | None = None,
    progress: bool = False,
    extra_metadata: dict[str, Any] | None = None,
    engine: str = DEFAULT_ENGINE,
) -> Path:
    """Train, then write the model directory: weights, model.json and curves.csv (the
    command line adds curves.png, drawn by :func:`selfnav.viz.plots.plot_curves`)."""
    config = config or TrainConfig()
    result = train(data, spec, config, progress, engine=engine)
    return save_result(result, data, spec, out, config, extra_metadata)


def save_result(
    result: TrainResult,
    data: TrainingSet | LabelledSet,
    spec: ModelSpec,
    out: str | Path,
    config: TrainConfig,
    extra_metadata: dict[str, Any] | None = None,
) -> Path:
    """Write a trained network's model directory: weights, model.json and curves.csv."""
    from selfnav.model.store import save_model

    out = Path(out)
    meta = {
        "seed": config.seed,
        "training": {**result.summary, "set": data.summary},
        **(extra_metadata or {}),
    }
    save_model(out, spec, result.tensors, meta)
    write_curves_csv(result.curves, out / "curves.csv")
    return out
