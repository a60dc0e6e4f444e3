"""``selfnav export``: a trained model as ONNX, for robots without PyTorch."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="export a trained model as ONNX",
        description="Write MODEL (a model directory) as an ONNX file that onnxruntime runs "
        "with no PyTorch: uint8 image in, the three decision probabilities out, the "
        "model's image spec in its metadata. `selfnav evaluate OUT.onnx` and "
        "load_controller('OUT.onnx') drive with it.",
    )
    p.add_argument("model", type=Path, metavar="MODEL", help="model directory")
    p.add_argument("--onnx", type=Path, required=True, metavar="OUT.onnx", help="ONNX file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from selfnav.model.onnx import export_onnx
    from selfnav.model.store import load_model

    if args.onnx.suffix != ".onnx":
        raise ValueError(f"{args.onnx}: the output file must end in .onnx")
    out = export_onnx(load_model(args.model), args.onnx)
    print(f"wrote {out}")
    return 0
