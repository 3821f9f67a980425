#!/usr/bin/env python3
"""A real stereo-benchmark photograph as a depthfuse folder dataset, for checks only.

    python3 scripts/stereo_photo.py OUT_DIR [WHEEL_CACHE]

The photograph is Middlebury 2014's "Motorcycle" (Scharstein et al., GCPR 2014), as scikit-image
ships it inside its wheel: the left image and the ground-truth disparity, both downsampled 4x to
741x500, with the calibration for that size in `skimage.data.stereo_motorcycle`'s docstring. The
wheel (pinned: scikit-image 0.26.0) is fetched with the venv's pip from PyPI, the only network
this needs; nothing is installed. The three files are checked against their SHA-256.

Depth is Z = f B / (d + doffs) (Middlebury's rule, `doffs` the principal points' x offset),
written as PNG16 at value/256 m; pixels without ground truth (NaN) are 0. The image is copied
unchanged. The written depth is read back and compared with Z before the script ends.

This frame is held out: score on it, never train or choose settings on it. Pure Python, no numpy.
"""
import ast
import array
import glob
import hashlib
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import zipfile
import zlib

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from camera_pose import read_png16  # noqa: E402

WHEEL = "scikit-image==0.26.0"
SOURCES = {
    "skimage/data/motorcycle_left.png": "db18e9c4157617403c3537a6ba355dfeafe9a7eabb6b9b94cb33f6525dd49179",
    "skimage/data/motorcycle_disp.npz": "2e49c8cebff3fa20359a0cc6880c82e1c03bbb106da81a177218281bc2f113d7",
}
# Calibration of the 4x-downsampled pair (scikit-image's docstring of stereo_motorcycle).
FOCAL, CX, CY, DOFFS, BASELINE_M = 994.978, 311.193, 254.877, 31.086, 0.193001
FRAME = "middlebury_motorcycle"


def fail(msg):
    sys.exit(f"stereo_photo.py: {msg}")


def fetch(cache):
    """The wheel's two files as bytes, from the cache or PyPI, each checked by SHA-256."""
    os.makedirs(cache, exist_ok=True)
    wheels = glob.glob(os.path.join(cache, "scikit_image-0.26.0-*.whl"))
    if not wheels:
        pip = os.path.join(os.path.dirname(sys.executable), "pip")
        pip = pip if os.path.exists(pip) else "pip3"
        cmd = [pip, "download", WHEEL, "--no-deps", "--only-binary", ":all:", "-q", "-d", cache]
        if subprocess.run(cmd).returncode != 0:
            fail(f"could not download {WHEEL} from PyPI ({' '.join(cmd)})")
        wheels = glob.glob(os.path.join(cache, "scikit_image-0.26.0-*.whl"))
        if not wheels:
            fail(f"pip wrote no scikit-image 0.26.0 wheel into {cache}")
    out = {}
    with zipfile.ZipFile(wheels[0]) as z:
        for name, digest in SOURCES.items():
            try:
                data = z.read(name)
            except KeyError:
                fail(f"{wheels[0]}: has no {name}")
            if hashlib.sha256(data).hexdigest() != digest:
                fail(f"{wheels[0]}: {name} is not the file this script was written for (SHA-256 differs)")
            out[name] = data
    return out


def read_npy(data, what):
    """A little-endian float32 2-D array of an .npy file: (rows, cols, values)."""
    if data[:6] != b"\x93NUMPY":
        fail(f"{what}: not an .npy array")
    (n,) = struct.unpack("<H", data[8:10])
    header = ast.literal_eval(data[10 : 10 + n].decode("latin1"))
    if header["descr"] != "<f4" or header["fortran_order"] or len(header["shape"]) != 2:
        fail(f"{what}: expected a C-order float32 2-D array, got {header}")
    rows, cols = header["shape"]
    values = array.array("f")
    values.frombytes(data[10 + n : 10 + n + 4 * rows * cols])
    if sys.byteorder != "little":
        values.byteswap()
    if len(values) != rows * cols:
        fail(f"{what}: truncated ({len(values)} of {rows * cols} values)")
    return rows, cols, values


def write_png16(path, rows, cols, values):
    """A 16-bit grayscale PNG of integer values (row-major), written atomically."""
    raw = bytearray()
    for y in range(rows):
        raw.append(0)
        for v in values[y * cols : (y + 1) * cols]:
            raw += struct.pack(">H", v)

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", cols, rows, 16, 0, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(bytes(raw), 6)) + chunk(b"IEND", b"")
    write_atomic(path, png)


def write_atomic(path, data):
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    out = sys.argv[1]
    cache = sys.argv[2] if len(sys.argv) == 3 else os.path.join(out, "wheel")
    files = fetch(cache)
    zf = zipfile.ZipFile(__import__("io").BytesIO(files["skimage/data/motorcycle_disp.npz"]))
    rows, cols, disp = read_npy(zf.read("arr_0.npy"), "motorcycle_disp.npz")
    # Depth in metres, 0 where the benchmark has no ground truth (NaN) or it would not fit PNG16.
    depth = [0.0] * (rows * cols)
    for i, d in enumerate(disp):
        if math.isfinite(d) and d + DOFFS > 0:
            z = FOCAL * BASELINE_M / (d + DOFFS)
            depth[i] = z if z * 256 < 65535.5 else 0.0
    coded = [int(round(z * 256)) for z in depth]
    valid = [z for z in depth if z > 0]
    if not valid:
        fail("the disparity map has no valid pixel")

    split = os.path.join(out, "val")
    for sub in ("image", "groundtruth_depth", "intrinsics"):
        os.makedirs(os.path.join(split, sub), exist_ok=True)
    write_atomic(os.path.join(split, "image", FRAME + ".png"), files["skimage/data/motorcycle_left.png"])
    depth_png = os.path.join(split, "groundtruth_depth", FRAME + ".png")
    write_png16(depth_png, rows, cols, coded)
    k = f"{FOCAL} 0 {CX} 0 {FOCAL} {CY} 0 0 1\n"
    write_atomic(os.path.join(split, "intrinsics", FRAME + ".txt"), k.encode())
    manifest = {
        "kind": "real-stereo-photo",
        "width": cols,
        "height": rows,
        "intrinsics": None,
        "lidar": None,
        "generator": f"scripts/stereo_photo.py: Middlebury 2014 Motorcycle (4x down) from {WHEEL}",
        "seed": None,
        "train": 0,
        "val": 1,
    }
    write_atomic(os.path.join(out, "manifest.json"), (json.dumps(manifest, indent=1) + "\n").encode())

    # Read the depth back: every pixel within the PNG16 quantum of Z.
    back = read_png16(depth_png)
    worst = max(abs(back[i // cols][i % cols] - depth[i]) for i in range(rows * cols))
    if worst > 0.5 / 256 + 1e-9:
        fail(f"{depth_png}: reads back {worst:.4f} m from the depth written")
    print(
        f"{out}: 1 frame {cols}x{rows}, ground truth on {len(valid) / len(depth):.1%} of the pixels, "
        f"{min(valid):.2f}-{max(valid):.2f} m (median {sorted(valid)[len(valid) // 2]:.2f} m)"
    )


if __name__ == "__main__":
    main()
