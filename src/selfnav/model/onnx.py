"""ONNX export of a trained model, and a runtime that needs only numpy and onnxruntime.

The graph is built straight from the stored tensors with ``onnx.helper`` (no
PyTorch): uint8 image in, the training mean subtracted, the three conv - batch
norm - ReLU (- max pool) blocks, the fully connected layer, softmax out (a
multi-label model: sigmoid safety and raw progress out, ``outputs`` (n, 6)); an
ensemble's members each get their blocks, and the head takes the mean of their logits. The
model's :class:`~selfnav.model.spec.ModelSpec` and decision rule ride along in
the file's metadata, so an ``.onnx`` file alone is enough to drive a robot.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from selfnav import atomic
from selfnav.model.spec import (
    BN_EPS,
    CLASSES,
    MODEL_FORMAT,
    DecisionRule,
    ModelError,
    ModelSpec,
    member_prefix,
)
from selfnav.model.store import Model

SPEC_KEY = "selfnav.spec"
RULE_KEY = "selfnav.decision_rule"
FORMAT_KEY = "selfnav.format"
OPSET = 17


def export_onnx(model: Model, out: str | Path) -> Path:
    """Write ``model`` as an ONNX file (opset 17) with its spec in the metadata."""
    try:
        import onnx
        from onnx import TensorProto, helper, numpy_helper
    except ImportError:
        raise ImportError("exporting to ONNX needs onnx: pip install 'selfnav[onnx]'") from None

    spec, t = model.spec, model.tensors
    inits = [
        numpy_helper.from_array(np.asarray(v, dtype=np.float32), name)
        for name, v in t.items()
        if name in spec.tensor_shapes()
    ]
    inits.append(numpy_helper.from_array(np.array([1], dtype=np.int64), "axis1"))
    nodes = [helper.make_node("Cast", ["image"], ["pixels"], to=TensorProto.FLOAT)]
    if spec.members == 1:
        nodes += _network(spec, "", "logits")
    else:  # an ensemble: each member's network, then the mean of their logits
        names = [f"{member_prefix(i)}logits" for i in range(spec.members)]
        for i, name in enumerate(names):
            nodes += _network(spec.network(), member_prefix(i), name)
        nodes.append(helper.make_node("Mean", names, ["logits"]))
    output = "probabilities" if spec.heads == "softmax" else "outputs"
    if spec.heads == "softmax":
        nodes.append(helper.make_node("Softmax", ["logits"], [output], axis=1))
    else:
        inits.append(numpy_helper.from_array(np.array([3, 3], dtype=np.int64), "halves"))
        nodes += [
            helper.make_node("Split", ["logits", "halves"], ["safety", "progress"], axis=1),
            helper.make_node("Sigmoid", ["safety"], ["p_safe"]),
            helper.make_node("Concat", ["p_safe", "progress"], [output], axis=1),
        ]
    graph = helper.make_graph(
        nodes,
        "selfnav_cnn",
        [helper.make_tensor_value_info("image", TensorProto.UINT8, ["n", spec.rows, spec.width])],
        [helper.make_tensor_value_info(output, TensorProto.FLOAT, ["n", spec.outputs])],
        inits,
    )
    proto = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="selfnav"
    )
    proto.ir_version = 8
    helper.set_model_props(
        proto,
        {
            SPEC_KEY: json.dumps(spec.to_dict()),
            FORMAT_KEY: MODEL_FORMAT,
            "selfnav.classes": ",".join(CLASSES),
            RULE_KEY: json.dumps(model.decision_rule.to_dict()),
        },
    )
    onnx.checker.check_model(proto)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(out, proto.SerializeToString())
    return out


def _network(spec: ModelSpec, prefix: str, logits: str) -> list:
    """Nodes of one network from ``pixels`` to ``logits``; its tensors' and its nodes'
    names start with ``prefix`` (an ensemble member's)."""
    from onnx import helper

    k1, _, _ = spec.kernel_rows()
    nodes = [
        helper.make_node("Sub", ["pixels", f"{prefix}input_mean"], [f"{prefix}centred"]),
        helper.make_node("Unsqueeze", [f"{prefix}centred", "axis1"], [f"{prefix}x0"]),
    ]
    pools = {"1": (2, 2) if spec.rows > 1 else (1, 2), "2": (1, 2), "3": None}
    x = f"{prefix}x0"
    for name, kh in (("1", k1), ("2", 1), ("3", 1)):
        pad = kh // 2
        nodes += [
            helper.make_node(
                "Conv",
                [x, f"{prefix}conv{name}.weight", f"{prefix}conv{name}.bias"],
                [f"{prefix}c{name}"],
                kernel_shape=[kh, 3],
                pads=[pad, 1, pad, 1],
            ),
            helper.make_node(
                "BatchNormalization",
                [
                    f"{prefix}c{name}",
                    f"{prefix}bn{name}.weight",
                    f"{prefix}bn{name}.bias",
                    f"{prefix}bn{name}.running_mean",
                    f"{prefix}bn{name}.running_var",
                ],
                [f"{prefix}n{name}"],
                epsilon=BN_EPS,
            ),
            helper.make_node("Relu", [f"{prefix}n{name}"], [f"{prefix}r{name}"]),
        ]
        x = f"{prefix}r{name}"
        pool = pools[name]
        if pool is not None:
            nodes.append(
                helper.make_node(
                    "MaxPool",
                    [x],
                    [f"{prefix}p{name}"],
                    kernel_shape=list(pool),
                    strides=list(pool),
                )
            )
            x = f"{prefix}p{name}"
    return [
        *nodes,
        helper.make_node("Flatten", [x], [f"{prefix}flat"], axis=1),
        helper.make_node(
            "Gemm", [f"{prefix}flat", f"{prefix}fc.weight", f"{prefix}fc.bias"], [logits], transB=1
        ),
    ]


class OnnxNet:
    """A selfnav network in an ONNX file, run by onnxruntime: no PyTorch anywhere.

    Raises:
        ModelError: the file is not a selfnav model of the expected shape.
    """

    def __init__(self, path: str | Path) -> None:
        try:
            import onnxruntime as ort
        except ImportError:
            raise ImportError(
                "running .onnx models needs onnxruntime: pip install 'selfnav[deploy]'"
            ) from None
        path = Path(path)
        try:
            options = ort.SessionOptions()
            options.intra_op_num_threads = 1
            self.session = ort.InferenceSession(
                str(path), options, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelError(f"{path}: not a readable ONNX model ({exc})") from None
        meta = self.session.get_modelmeta().custom_metadata_map
        if SPEC_KEY not in meta:
            raise ModelError(f"{path}: an ONNX file, but not a selfnav model (no {SPEC_KEY})")
        try:
            raw_spec = json.loads(meta[SPEC_KEY])
        except (ValueError, RecursionError):
            raise ModelError(f"{path}: {SPEC_KEY} metadata is not JSON") from None
        self.spec = ModelSpec.from_dict(raw_spec)
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        want_in = ["n", self.spec.rows, self.spec.width]
        if (
            len(inputs) != 1
            or list(inputs[0].shape)[1:] != want_in[1:]
            or inputs[0].type != "tensor(uint8)"
        ):
            raise ModelError(
                f"{path}: input {[(i.name, i.shape, i.type) for i in inputs]} does "
                f"not match a {self.spec.image_type} selfnav model (uint8 {want_in})"
            )
        if len(outputs) != 1 or list(outputs[0].shape)[1:] != [self.spec.outputs]:
            raise ModelError(
                f"{path}: output {[(o.name, o.shape) for o in outputs]} is not the "
                f"{self.spec.outputs} outputs of a {self.spec.heads} selfnav model"
            )
        self.decision_rule = DecisionRule.from_dict(
            json.loads(meta[RULE_KEY]) if RULE_KEY in meta else None
        )
        self._input = inputs[0].name
        self._probe(path)

    def _probe(self, path: Path) -> None:
        """Run the network on a few fixed images and refuse it unless every output is
        what its head promises - a probability distribution (finite, >= 0, summing to 1),
        or for a multi-label head safety probabilities in [0, 1] and finite progress: a
        crafted or broken file must not drive a robot."""
        rng = np.random.default_rng(0)
        shape = (4, self.spec.rows, self.spec.width)
        probe = rng.integers(0, 256, size=shape, dtype=np.uint8)
        probe[0] = 255  # open space
        probe[1] = 0  # everything touching
        try:
            out = np.asarray(self.session.run(None, {self._input: probe})[0], dtype=np.float64)
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelError(f"{path}: fails on a probe input ({str(exc)[:100]})") from None
        k = len(CLASSES)
        if self.spec.heads == "multilabel":
            safety = out[:, :k] if out.ndim == 2 else out
            valid = (
                out.shape == (len(probe), 2 * k)
                and bool(np.all(np.isfinite(out)))
                and bool(np.all((safety >= 0) & (safety <= 1)))
            )
        else:
            valid = (
                out.shape == (len(probe), k)
                and bool(np.all(np.isfinite(out)))
                and not np.any(out < 0)
                and bool(np.allclose(out.sum(axis=1), 1.0, atol=1e-3))
            )
        if not valid:
            wanted = (
                "safety probabilities and finite progress"
                if self.spec.heads == "multilabel"
                else "decision probabilities"
            )
            raise ModelError(
                f"{path}: outputs on a probe input are not {wanted} "
                "(NaN, out of range, or not summing to 1)"
            )

    def outputs(self, images: ArrayLike) -> NDArray[np.float32]:
        """The head's outputs (n, 3) or (n, 6) for uint8 images (n, rows, width), or one."""
        return self.probabilities(images)

    def probabilities(self, images: ArrayLike) -> NDArray[np.float32]:
        """Softmax outputs (n, 3) for uint8 images (n, rows, width), or (3,) for one
        (a multi-label model's (n, 6) outputs; see :meth:`outputs`)."""
        x = np.asarray(images, dtype=np.uint8)
        single = x.ndim == 2
        if x.shape[-2:] != (self.spec.rows, self.spec.width):
            raise ModelError(
                f"this is a {self.spec.image_type} model: it needs images of shape "
                f"(n, {self.spec.rows}, {self.spec.width}), got {x.shape}"
            )
        out = self.session.run(None, {self._input: x[None] if single else x})[0]
        return out[0] if single else out
