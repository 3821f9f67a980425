#!/usr/bin/env python3
"""Camera height and pitch of each frame of a folder dataset, from its ground-truth depth.

    python3 scripts/camera_pose.py DATASET_DIR [SPLIT]

Fits the floor plane to the valid depth in the bottom fifth of the image (the middle 40% of
the columns), back-projected with the frame's intrinsics, by least squares with outliers
dropped (residuals over 8 cm by the last pass). The plane gives the camera's height above the
floor, its pitch (degrees down) and roll. A frame whose fit keeps under 80% of those pixels has
no floor there (furniture, a wall) and is reported as such, as is a plane under 30 cm below
the camera. Compares synthetic camera poses with real ones: DATASET_DIR may be a synthetic set
or a folder of real RGB-D rooms in depthfuse's folder format (docs/data.md, "Real frames").
Pure Python, no numpy.
"""
import math
import os
import struct
import sys
import zlib


def read_png16(path):
    """A 16-bit grayscale PNG as rows of values / 256 (metres in depthfuse's format)."""
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        sys.exit(f"{path}: not a PNG")
    i, idat, width = 8, b"", None
    while i < len(data):
        (n,) = struct.unpack(">I", data[i : i + 4])
        kind, chunk = data[i + 4 : i + 8], data[i + 8 : i + 8 + n]
        i += 12 + n
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", chunk[:10])
            if (depth, colour) != (16, 0):
                sys.exit(f"{path}: not a 16-bit grayscale PNG")
        elif kind == b"IDAT":
            idat += chunk
    raw, stride, bpp = zlib.decompress(idat), width * 2, 2
    rows, prev, p = [], bytearray(stride), 0
    for _ in range(height):
        f, line = raw[p], bytearray(raw[p + 1 : p + 1 + stride])
        p += 1 + stride
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b, c = prev[x], (prev[x - bpp] if x >= bpp else 0)
            if f == 1:
                line[x] = (line[x] + a) & 255
            elif f == 2:
                line[x] = (line[x] + b) & 255
            elif f == 3:
                line[x] = (line[x] + ((a + b) >> 1)) & 255
            elif f == 4:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                pr = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[x] = (line[x] + pr) & 255
        rows.append([(line[2 * x] << 8 | line[2 * x + 1]) / 256.0 for x in range(width)])
        prev = line
    return rows


def solve3(a, b):
    m = [a[i][:] + [b[i]] for i in range(3)]
    for i in range(3):
        piv = max(range(i, 3), key=lambda r: abs(m[r][i]))
        m[i], m[piv] = m[piv], m[i]
        if abs(m[i][i]) < 1e-12:
            return None
        for r in range(3):
            if r != i:
                f = m[r][i] / m[i][i]
                for c in range(4):
                    m[r][c] -= f * m[i][c]
    return [m[i][3] / m[i][i] for i in range(3)]


def floor_pose(depth, k):
    """(height m, pitch deg down, roll deg, inlier share) of the floor below the camera, or None."""
    fx, cx, fy, cy = k[0], k[2], k[4], k[5]
    h, w = len(depth), len(depth[0])
    step = max(1, w // 320)
    pts = [
        ((u - cx) * z / fx, (v - cy) * z / fy, z)
        for v in range(int(h * 0.8), h, step)
        for u in range(int(w * 0.3), int(w * 0.7), step)
        if (z := depth[v][u]) > 0
    ]
    if len(pts) < 50:
        return None
    keep = pts
    for tol in [0.3, 0.15, 0.08]:
        # Camera y points down: the floor is y = a x + b z + c.
        ata = [[0.0] * 3 for _ in range(3)]
        aty = [0.0] * 3
        for x, y, z in keep:
            r = (x, z, 1.0)
            for i in range(3):
                aty[i] += r[i] * y
                for j in range(3):
                    ata[i][j] += r[i] * r[j]
        sol = solve3(ata, aty)
        if sol is None:
            return None
        a, b, c = sol
        keep = [p for p in pts if abs(a * p[0] + b * p[2] + c - p[1]) < tol]
        if len(keep) < 50:
            return None
    norm = math.sqrt(a * a + 1 + b * b)
    return c / norm, math.degrees(math.atan(-b)), math.degrees(math.atan(a)), len(keep) / len(pts)


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    root = sys.argv[1]
    split = sys.argv[2] if len(sys.argv) > 2 else "val"
    gt_dir = os.path.join(root, split, "groundtruth_depth")
    if not os.path.isdir(gt_dir):
        sys.exit(f"{gt_dir}: missing (a folder dataset with a {split} split?)")
    poses = []
    print("| frame | camera height (m) | pitch (deg down) | roll (deg) | floor share |")
    print("|---|---|---|---|---|")
    for name in sorted(os.listdir(gt_dir)):
        stem = os.path.splitext(name)[0]
        k_path = os.path.join(root, split, "intrinsics", stem + ".txt")
        if not os.path.exists(k_path):
            sys.exit(f"{k_path}: missing")
        try:
            k = [float(v) for v in open(k_path).read().split()]
            if len(k) != 9:
                raise ValueError(f"{len(k)} numbers, expected a 3x3 matrix")
        except ValueError as e:
            sys.exit(f"{k_path}: not intrinsics ({e})")
        gt_path = os.path.join(gt_dir, name)
        try:
            depth = read_png16(gt_path)
        except (zlib.error, struct.error, IndexError, UnboundLocalError) as e:
            sys.exit(f"{gt_path}: corrupt PNG ({e})")
        pose = floor_pose(depth, k)
        # Under 30 cm "below" the camera is a tabletop or a wall, not the floor.
        if pose is None or pose[3] < 0.8 or pose[0] < 0.3:
            print(f"| {stem} | no floor in the bottom fifth | | | |")
            continue
        poses.append(pose)
        print(f"| {stem} | {pose[0]:.2f} | {pose[1]:.1f} | {pose[2]:.1f} | {pose[3]:.2f} |")
    if poses:
        def q(vals, f):
            vals = sorted(vals)
            return vals[min(len(vals) - 1, int(f * len(vals)))]
        for i, what in [(0, "height (m)"), (1, "pitch (deg down)")]:
            vals = [p[i] for p in poses]
            print(f"{what}: {len(vals)} frames with a floor; min {min(vals):.2f}, quartiles "
                  f"{q(vals, 0.25):.2f} / {q(vals, 0.5):.2f} / {q(vals, 0.75):.2f}, max {max(vals):.2f}")


if __name__ == "__main__":
    main()
