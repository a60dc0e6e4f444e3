"""The navigation CNN (SPEC section 7): its description, its weights on disk, and inference.

Three layers that point one way:

* :mod:`selfnav.model.spec` - what a model is (image type, pixel mapping, format
  version) and the names and shapes of its tensors; no framework needed;
* :mod:`selfnav.model.store` - a model directory: ``weights.safetensors`` plus
  ``model.json``; loading never unpickles and checks every tensor;
* :mod:`selfnav.model.numpy_net` - the torch-free forward pass robots run;
* :mod:`selfnav.model.torch_net` - the same network in PyTorch, for training
  (imports torch, which the rest of selfnav never needs);
* :mod:`selfnav.model.kernels` - the CPU kernels training may use, pinned here,
  before anything imports torch, so that weights do not depend on the CPU.
"""

from selfnav.model.kernels import pin_cpu_kernels
from selfnav.model.numpy_net import NumpyCNN
from selfnav.model.spec import MODEL_FORMAT, ModelError, ModelSpec
from selfnav.model.store import Model, load_model, save_model

# None of the modules above imports torch; torch_net, training and onnx come after.
pin_cpu_kernels()

__all__ = [
    "MODEL_FORMAT",
    "Model",
    "ModelError",
    "ModelSpec",
    "NumpyCNN",
    "load_model",
    "save_model",
]
