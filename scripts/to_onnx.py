#!/usr/bin/env python3
"""A depthfuse TorchScript module (`depthfuse export --format torchscript`) as ONNX, and a check
that runs both on the same inputs.

    .venv/bin/python scripts/to_onnx.py MODEL.pt MODEL.onnx [--opset 17] [--size HxW]
    .venv/bin/python scripts/to_onnx.py check MODEL.pt MODEL.onnx --rgb RGB.f32 \
        --sparse SPARSE.f32 --out DIR

The conversion loads the module with torch.jit.load and exports it with PyTorch's
TorchScript-based exporter (torch.onnx.export(..., dynamo=False), which needs the `onnx`
package), inputs `rgb` (1, 3, H, W) float32 in [0, 1] and `sparse` (1, 1, H, W) float32 metres
(0 = none), output `depth` (1, 1, H, W) float32 metres, at the fixed size the module was traced
at (its class name, depthfuse_HxW, says which; --size when it does not), then checks the file
with onnx.checker. TensorRT on a Jetson: trtexec --onnx=MODEL.onnx --saveEngine=MODEL.engine
(--fp16 for half precision).

`check` reads raw float32 files (little-endian, C order, the shapes above), runs the TorchScript
module in PyTorch and the ONNX file in onnxruntime (CPU), and writes DIR/torchscript.f32 and
DIR/onnx.f32 (the depth, raw float32). The `onnx` and `onnxruntime` packages come from `make
setup` (scripts/setup.sh).
"""

import argparse
import os
import re
import sys
import warnings

INPUTS = ["rgb", "sparse"]
OUTPUT = "depth"


def traced_size(module, size):
    """The (H, W) the module was traced at: --size, else its class name depthfuse_HxW."""
    if size:
        m = re.fullmatch(r"(\d+)x(\d+)", size)
        if not m:
            sys.exit(f"to_onnx.py: --size {size!r}: expected HxW, e.g. 96x128")
        return int(m.group(1)), int(m.group(2))
    m = re.fullmatch(r"depthfuse_(\d+)x(\d+)", module.original_name)
    if not m:
        sys.exit(
            f"to_onnx.py: module {module.original_name!r} does not say its input size "
            "(not from `depthfuse export --format torchscript`?): give --size HxW"
        )
    return int(m.group(1)), int(m.group(2))


def example_inputs(torch, h, w):
    rgb = torch.full((1, 3, h, w), 0.5)
    sparse = torch.zeros((1, 1, h, w))
    sparse[:, :, h // 2, :] = 3.0
    return rgb, sparse


def convert(args):
    import torch
    import onnx

    module = torch.jit.load(args.model, map_location="cpu").eval()
    h, w = traced_size(module, args.size)
    tmp = f"{args.onnx}.tmp-{os.getpid()}"
    with warnings.catch_warnings():
        # The legacy exporter is deprecated in favour of torch.export, which takes Python
        # modules, not TorchScript; and a ScriptModule has no Python signature to inspect.
        warnings.simplefilter("ignore")
        with torch.no_grad():
            torch.onnx.export(
                module,
                example_inputs(torch, h, w),
                tmp,
                input_names=INPUTS,
                output_names=[OUTPUT],
                opset_version=args.opset,
                do_constant_folding=True,
                dynamo=False,
            )
    try:
        onnx.checker.check_model(onnx.load(tmp), full_check=True)
    except Exception:
        os.remove(tmp)
        raise
    os.replace(tmp, args.onnx)
    mb = os.path.getsize(args.onnx) / 1e6
    print(
        f"{args.model} -> {args.onnx} (ONNX opset {args.opset}, {mb:.1f} MB, checked): "
        f"rgb (1, 3, {h}, {w}), sparse (1, 1, {h}, {w}) -> depth (1, 1, {h}, {w})"
    )


def check(args):
    """Runs the TorchScript module and its ONNX file on the same raw inputs."""
    import numpy as np
    import onnxruntime as ort
    import torch

    module = torch.jit.load(args.model, map_location="cpu").eval()
    h, w = traced_size(module, args.size)

    def raw(path, shape):
        a = np.fromfile(path, dtype="<f4")
        n = int(np.prod(shape))
        if a.size != n:
            sys.exit(f"to_onnx.py: {path}: {a.size} float32 values, expected {n} for {shape}")
        return a.reshape(shape)

    rgb = raw(args.rgb, (1, 3, h, w))
    sparse = raw(args.sparse, (1, 1, h, w))
    with torch.no_grad():
        ts = module(torch.from_numpy(rgb), torch.from_numpy(sparse)).numpy()
    runner = ort.InferenceSession(args.onnx, providers=["CPUExecutionProvider"])
    names = [i.name for i in runner.get_inputs()]
    if names != INPUTS:
        sys.exit(f"to_onnx.py: {args.onnx}: inputs {names}, expected {INPUTS}")
    (ox,) = runner.run([OUTPUT], {"rgb": rgb, "sparse": sparse})
    os.makedirs(args.out, exist_ok=True)
    for name, a in [("torchscript", ts), ("onnx", ox)]:
        if a.shape != (1, 1, h, w):
            sys.exit(f"to_onnx.py: {name} output of shape {a.shape}, expected {(1, 1, h, w)}")
        a.astype("<f4").tofile(os.path.join(args.out, f"{name}.f32"))
    print(
        f"torchscript and onnx outputs in {args.out}: max |difference| between them "
        f"{float(np.abs(ts - ox).max()):.3g} m (torch {torch.__version__}, onnxruntime "
        f"{ort.__version__})"
    )


def main(argv):
    if argv and argv[0] == "check":
        p = argparse.ArgumentParser(prog="to_onnx.py check", description=check.__doc__)
        p.add_argument("model", help="the TorchScript module (.pt)")
        p.add_argument("onnx", help="its ONNX file")
        p.add_argument("--rgb", required=True, help="raw float32 (1, 3, H, W) in [0, 1]")
        p.add_argument("--sparse", required=True, help="raw float32 (1, 1, H, W) metres")
        p.add_argument("--out", required=True, help="folder for torchscript.f32 and onnx.f32")
        p.add_argument("--size", help="HxW when the module's name does not say it")
        check(p.parse_args(argv[1:]))
        return
    p = argparse.ArgumentParser(
        prog="to_onnx.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", help="the TorchScript module (.pt)")
    p.add_argument("onnx", help="the ONNX file to write")
    p.add_argument("--opset", type=int, default=17, help="ONNX opset (default 17)")
    p.add_argument("--size", help="HxW when the module's name does not say it")
    convert(p.parse_args(argv))


if __name__ == "__main__":
    main(sys.argv[1:])
