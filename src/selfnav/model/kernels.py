"""Which CPU kernels PyTorch and its libraries run while training, pinned so that the same
commit, set and seed give the same weights on any x86-64 CPU with AVX2.

Left alone, each library picks kernels for the CPU it finds: ATen's vectorised
loops (batch norm, reductions) use AVX-512 where present, oneDNN's convolutions
JIT-compile for the widest ISA, MKL's matrix products take a per-CPU branch. Each
choice sums in its own order, and SGD carries the last-bit differences into
different weights. On this project's AVX2 machines, an unpinned MKL run and
``MKL_CBWR=AVX2`` give the same weights, while ``MKL_CBWR=COMPATIBLE`` or
``ATEN_CPU_CAPABILITY=default`` give others (``BENCHMARKS.md``), so these pins
change nothing here and make a wider CPU take the same paths.

The libraries read these variables once, when they first run; they are set
(unless the user set them) when :mod:`selfnav.model` is imported, which is before
selfnav imports torch. A process that imported torch and ran it earlier keeps
the kernels it already chose. Threads are the other half: training uses a fixed
``TrainConfig.threads`` (one by default).
"""

from __future__ import annotations

import os

#: Environment variables and the kernel family each pins.
PINNED_KERNELS = {
    "ATEN_CPU_CAPABILITY": "avx2",  # ATen's own vectorised kernels
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # oneDNN convolutions, pooling
    "MKL_CBWR": "AVX2",  # MKL's conditional numerical reproducibility branch
}

#: What a training process imports before its first step, in order: the pins, then
#: torch. A fork server preloads them so that its workers do not each pay for them
#: (``selfnav.pools``). Autograd training also imports the compiler configuration that
#: ``torch.use_deterministic_algorithms`` sets (with ``torch._dynamo`` and sympy: as
#: much CPU again as torch itself); the hand-written engine, reproduce's, does not.
TRAINING_IMPORTS = ("selfnav.model.kernels", "torch")


def pin_cpu_kernels() -> dict[str, str]:
    """Set each pin the environment does not already set; returns the values in force."""
    for name, value in PINNED_KERNELS.items():
        os.environ.setdefault(name, value)
    return {name: os.environ[name] for name in PINNED_KERNELS}
