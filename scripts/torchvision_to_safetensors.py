"""Converts a torchvision ResNet state_dict (.pth, as torch.save or torchvision's model zoo
writes it) into the safetensors file that `depthfuse train --pretrained FILE` reads.

    .venv/bin/python scripts/torchvision_to_safetensors.py resnet50-0676ba61.pth resnet50.safetensors

Needs only the project's venv (torch); the safetensors format is written here directly
(an 8-byte little-endian header length, a JSON header of name -> dtype, shape and byte offsets,
then the raw little-endian tensor bytes). Checkpoints that wrap the state_dict
(`{"state_dict": ...}`, `{"model": ...}`) and DataParallel's `module.` prefixes are unwrapped.
"""

import ctypes
import json
import os
import struct
import sys

import torch

DTYPES = {
    torch.float32: "F32",
    torch.float16: "F16",
    torch.bfloat16: "BF16",
    torch.float64: "F64",
    torch.int64: "I64",
    torch.int32: "I32",
}


def state_dict_of(obj, path):
    for key in ("state_dict", "model"):
        if isinstance(obj, dict) and isinstance(obj.get(key), dict):
            obj = obj[key]
    if not isinstance(obj, dict) or not obj:
        sys.exit(f"{path}: not a state_dict (a dict of tensors)")
    out = {}
    for name, t in obj.items():
        if not isinstance(t, torch.Tensor):
            sys.exit(f"{path}: `{name}` is not a tensor")
        if t.dtype not in DTYPES:
            sys.exit(f"{path}: `{name}` has dtype {t.dtype}, which depthfuse does not read")
        out[name.removeprefix("module.")] = t.detach().cpu().contiguous()
    return out


def write_safetensors(tensors, path):
    header, offset, blobs = {}, 0, []
    for name in sorted(tensors):
        t = tensors[name]
        # The tensor's own bytes (contiguous, CPU), without numpy, which the venv lacks.
        raw = ctypes.string_at(t.data_ptr(), t.numel() * t.element_size()) if t.numel() else b""
        header[name] = {
            "dtype": DTYPES[t.dtype],
            "shape": list(t.shape),
            "data_offsets": [offset, offset + len(raw)],
        }
        offset += len(raw)
        blobs.append(raw)
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)  # the data starts 8-byte aligned
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for raw in blobs:
            f.write(raw)
    os.replace(tmp, path)  # never a half-written file under the final name


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    src, dst = sys.argv[1], sys.argv[2]
    try:
        obj = torch.load(src, map_location="cpu", weights_only=True)
    except Exception as e:  # a missing, truncated or non-torch file
        sys.exit(f"{src}: cannot read a torch checkpoint: {e}")
    tensors = state_dict_of(obj, src)
    write_safetensors(tensors, dst)
    print(f"{src}: {len(tensors)} tensors -> {dst}")


if __name__ == "__main__":
    main()
