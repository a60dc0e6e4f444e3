"""The CNN of SPEC section 7 in PyTorch, for training; see :mod:`selfnav.model.spec`.

Only training needs this module (``pip install selfnav[train]``); it imports torch
at the top, so nothing else in selfnav imports it except lazily.
"""

from __future__ import annotations

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from selfnav.model.spec import BN_EPS, CHANNELS, ModelSpec


class SelfNavCNN(nn.Module):
    """conv-BN-ReLU-pool x2, conv-BN-ReLU, fully connected 3; input uint8 (n, rows, width)."""

    input_mean: torch.Tensor

    def __init__(self, spec: ModelSpec) -> None:
        super().__init__()
        self.spec = spec
        k1, k2, k3 = spec.kernel_rows()
        c1, c2, c3 = CHANNELS
        self.register_buffer("input_mean", torch.zeros(spec.rows, spec.width))
        self.conv1 = nn.Conv2d(1, c1, (k1, 3), padding=(k1 // 2, 1))
        self.bn1 = nn.BatchNorm2d(c1, eps=BN_EPS)
        self.pool1 = nn.MaxPool2d((2, 2) if spec.rows > 1 else (1, 2))
        self.conv2 = nn.Conv2d(c1, c2, (k2, 3), padding=(k2 // 2, 1))
        self.bn2 = nn.BatchNorm2d(c2, eps=BN_EPS)
        self.pool2 = nn.MaxPool2d((1, 2))
        self.conv3 = nn.Conv2d(c2, c3, (k3, 3), padding=(k3 // 2, 1))
        self.bn3 = nn.BatchNorm2d(c3, eps=BN_EPS)
        self.fc = nn.Linear(c3 * spec.pooled_widths()[1], spec.outputs)
        for layer in (self.conv1, self.conv2, self.conv3, self.fc):
            nn.init.xavier_uniform_(layer.weight)  # MATLAB's default 'glorot'
            if layer.bias is not None:
                nn.init.zeros_(layer.bias)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.forward_centred(images.float() - self.input_mean)

    def forward_centred(self, centred: torch.Tensor) -> torch.Tensor:
        """The network after the input-mean subtraction (training centres once)."""
        # Channels-last is some 20 % faster for these tiny maps on CPU; same numbers.
        x = centred.unsqueeze(1).contiguous(memory_format=torch.channels_last)
        # Max pool before ReLU: the same values and gradients as ReLU first (both are
        # monotonic, and a pool window at or below zero passes no gradient either way),
        # on a half or a quarter of the values.
        x = torch.relu(self.pool1(self.bn1(self.conv1(x))))
        x = torch.relu(self.pool2(self.bn2(self.conv2(x))))
        x = torch.relu(self.bn3(self.conv3(x)))
        return self.fc(x.flatten(1))

    def outputs(self, images: torch.Tensor) -> torch.Tensor:
        """The head's outputs as :meth:`selfnav.model.NumpyCNN.outputs` gives them."""
        return self.head(self(images))

    def head(self, z: torch.Tensor) -> torch.Tensor:
        """Logits (n, outputs) to the head's outputs (an ensemble's mean logits too)."""
        if self.spec.heads == "softmax":
            return torch.softmax(z, dim=-1)
        return torch.cat((torch.sigmoid(z[:, :3]), z[:, 3:]), dim=1)

    def tensors(self) -> dict[str, NDArray[np.float32]]:
        """The stored tensors (see ``ModelSpec.tensor_shapes``) as float32 numpy arrays."""
        names = self.spec.tensor_shapes()
        state = self.state_dict()
        return {
            k: np.ascontiguousarray(state[k].detach().cpu().numpy(), dtype=np.float32)
            for k in names
        }

    @classmethod
    def from_tensors(cls, spec: ModelSpec, tensors: dict[str, NDArray]) -> SelfNavCNN:
        """A network holding saved tensors, in evaluation mode."""
        net = cls(spec)
        state = {k: torch.from_numpy(np.asarray(v, dtype=np.float32)) for k, v in tensors.items()}
        net.load_state_dict(state, strict=False)
        return net.eval()
