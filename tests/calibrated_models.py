"""Untrained networks with real input statistics: a model in milliseconds, for tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def calibrated_model(
    path: Path, spec: Any, images: np.ndarray, seed: int, metadata: dict | None = None
) -> Path:
    """Save an untrained network of ``spec`` whose input mean and batch-norm statistics are
    those of ``images`` (n, rows, 67): on real scans it picks every move, as a trained one
    does, where a network centred on nothing would mostly pick one."""
    import torch

    from selfnav.model.store import save_model
    from selfnav.model.torch_net import SelfNavCNN

    torch.manual_seed(seed)
    net = SelfNavCNN(spec)
    x = torch.from_numpy(images)
    with torch.no_grad():
        net.input_mean.copy_(x.float().mean(0))
        for bn in (net.bn1, net.bn2, net.bn3):
            bn.reset_running_stats()
            bn.momentum = None  # a plain average over what it sees
        net.train()(x)
    return save_model(path, spec, net.tensors(), metadata)
