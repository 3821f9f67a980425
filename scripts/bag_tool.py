#!/usr/bin/env python3
"""An independent ROS 2 bag writer and reader for depthfuse's tests (tests/bag.rs).

It uses Foxglove's Python `mcap` and `mcap-ros2-support` (installed into .venv by
scripts/setup.sh), not depthfuse's own MCAP or CDR code, so a bug in one side cannot hide
itself in the other.

  bag_tool.py write SEQ_DIR OUT.mcap [--compressed] [--no-tf] [--inf-scans] [--info-width W]
      [--chunk-size BYTES] [--lz4]
      a depthfuse sequence folder (images/STAMP.png, scans.jsonl, camera_info.yaml,
      laser_to_camera.yaml) as a ROS 2 bag: /camera/image_raw (sensor_msgs/msg/Image rgb8, or
      /camera/image_raw/compressed png with --compressed), /camera/camera_info, /scan and
      /tf_static (camera_optical -> laser). For error tests: --no-tf leaves out the transform,
      --inf-scans writes every range as inf, --info-width gives CameraInfo another width.
      Chunks are zstd-compressed (the library's default), or lz4 with --lz4.
  bag_tool.py read IN.mcap OUT_DIR
      every message of IN.mcap on a /depthfuse/ topic into OUT_DIR: index.json (topic, schema,
      encoding, frame_id, stamp, size, log time) and one .f32 file of little-endian floats each.
"""
import json
import math
import os
import struct
import sys
import zlib

import yaml
from mcap_ros2.reader import read_ros2_messages
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer

HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
TIME = "int32 sec\nuint32 nanosec\n"
SEP = "=" * 80 + "\n"


def with_header(body, *extra):
    text = body + SEP + "MSG: std_msgs/Header\n" + HEADER + SEP + "MSG: builtin_interfaces/Time\n" + TIME
    for name, fields in extra:
        text += SEP + "MSG: " + name + "\n" + fields
    return text


SCHEMAS = {
    "sensor_msgs/msg/Image": with_header(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data\n"
    ),
    "sensor_msgs/msg/CompressedImage": with_header(
        "std_msgs/Header header\nstring format\nuint8[] data\n"
    ),
    "sensor_msgs/msg/CameraInfo": with_header(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n"
        "uint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
        ("sensor_msgs/RegionOfInterest",
         "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"),
    ),
    "sensor_msgs/msg/LaserScan": with_header(
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n"
    ),
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n" + SEP
    + "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/Transform transform\n" + SEP + "MSG: std_msgs/Header\n" + HEADER + SEP
    + "MSG: builtin_interfaces/Time\n" + TIME + SEP + "MSG: geometry_msgs/Transform\n"
    "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n" + SEP
    + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n" + SEP
    + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
}


def read_png_rgb8(path):
    """8-bit RGB or RGBA PNG, not interlaced, as (width, height, rgb bytes): the standard
    library's zlib and the five PNG filters, so no image library is needed."""
    with open(path, "rb") as f:
        data = f.read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    pos, idat, width = 8, b"", None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            width, height, depth, color, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and color in (2, 6) and interlace == 0, (path, depth, color)
            channels = 3 if color == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = width * channels
    out = bytearray()
    prev = bytearray(stride)
    for y in range(height):
        line = raw[y * (stride + 1):(y + 1) * (stride + 1)]
        filt, row = line[0], bytearray(line[1:])
        for i in range(stride):
            a = row[i - channels] if i >= channels else 0
            b = prev[i]
            c = prev[i - channels] if i >= channels else 0
            if filt == 1:
                row[i] = (row[i] + a) & 255
            elif filt == 2:
                row[i] = (row[i] + b) & 255
            elif filt == 3:
                row[i] = (row[i] + (a + b) // 2) & 255
            elif filt == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                row[i] = (row[i] + pred) & 255
        prev = row
        if channels == 4:
            for x in range(width):
                out += row[4 * x:4 * x + 3]
        else:
            out += row
    return width, height, bytes(out)


def stamp_of(t):
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def write(seq, out, compressed, no_tf=False, inf_scans=False, info_width=None, chunk_size=1 << 20,
          lz4=False):
    cam = yaml.safe_load(open(os.path.join(seq, "camera_info.yaml")))
    tf = yaml.safe_load(open(os.path.join(seq, "laser_to_camera.yaml")))
    scans = [json.loads(l) for l in open(os.path.join(seq, "scans.jsonl")) if l.strip()]
    images = sorted(
        (float(n[:-4]), n) for n in os.listdir(os.path.join(seq, "images")) if n.endswith(".png")
    )
    k = cam["camera_matrix"]["data"]
    events = [(t, "image", n) for t, n in images] + [(s["stamp"], "scan", s) for s in scans]
    events.sort(key=lambda e: e[0])
    with open(out, "wb") as f:
        w = Writer(f, chunk_size=chunk_size,
                   compression=CompressionType.LZ4 if lz4 else CompressionType.ZSTD)
        schemas = {name: w.register_msgdef(name, text) for name, text in SCHEMAS.items()}
        t0 = events[0][0]
        tr, q = tf["translation"], tf["rotation"]
        transform = {
            "header": {"stamp": stamp_of(t0), "frame_id": "camera_optical"},
            "child_frame_id": "laser",
            "transform": {
                "translation": {"x": tr[0], "y": tr[1], "z": tr[2]},
                "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
            },
        }
        if not no_tf:
            w.write_message("/tf_static", schemas["tf2_msgs/msg/TFMessage"],
                            {"transforms": [transform]}, log_time=round(t0 * 1e9))
        for t, kind, item in events:
            header = {"stamp": stamp_of(t), "frame_id": "camera_optical"}
            ns = round(t * 1e9)
            if kind == "image":
                path = os.path.join(seq, "images", item)
                if compressed:
                    msg = {"header": header, "format": "png", "data": open(path, "rb").read()}
                    w.write_message("/camera/image_raw/compressed",
                                    schemas["sensor_msgs/msg/CompressedImage"], msg, log_time=ns)
                else:
                    width, height, rgb = read_png_rgb8(path)
                    msg = {"header": header, "height": height, "width": width, "encoding": "rgb8",
                           "is_bigendian": 0, "step": 3 * width, "data": rgb}
                    w.write_message("/camera/image_raw", schemas["sensor_msgs/msg/Image"], msg,
                                    log_time=ns)
                info = {
                    "header": header, "height": cam["image_height"],
                    "width": info_width or cam["image_width"],
                    "distortion_model": "plumb_bob", "d": [0.0] * 5, "k": [float(v) for v in k],
                    "r": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                    "p": [float(k[0]), 0, float(k[2]), 0, 0, float(k[4]), float(k[5]), 0, 0, 0, 1.0, 0],
                    "binning_x": 0, "binning_y": 0,
                    "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
                }
                w.write_message("/camera/camera_info", schemas["sensor_msgs/msg/CameraInfo"], info,
                                log_time=ns)
            else:
                ranges = [math.inf if r is None or inf_scans else float(r) for r in item["ranges"]]
                n = len(ranges)
                msg = {
                    "header": {"stamp": stamp_of(t), "frame_id": "laser"},
                    "angle_min": item["angle_min"],
                    "angle_max": item["angle_min"] + (n - 1) * item["angle_increment"],
                    "angle_increment": item["angle_increment"], "time_increment": 0.0,
                    "scan_time": 0.0, "range_min": item["range_min"],
                    "range_max": item["range_max"], "ranges": ranges, "intensities": [],
                }
                w.write_message("/scan", schemas["sensor_msgs/msg/LaserScan"], msg, log_time=ns)
        w.finish()


def read(path, out):
    os.makedirs(out, exist_ok=True)
    index = []
    for i, m in enumerate(read_ros2_messages(path)):
        topic = m.channel.topic
        if not topic.startswith("/depthfuse/"):
            continue
        msg = m.ros_msg
        entry = {"topic": topic, "schema": m.schema.name, "log_time": m.log_time_ns,
                 "frame_id": msg.header.frame_id,
                 "stamp": [msg.header.stamp.sec, msg.header.stamp.nanosec]}
        if m.schema.name == "sensor_msgs/msg/Image":
            name = f"{i:06}.f32"
            entry.update({"encoding": msg.encoding, "width": msg.width, "height": msg.height,
                          "step": msg.step, "file": name})
            with open(os.path.join(out, name), "wb") as f:
                f.write(bytes(msg.data))
        elif m.schema.name == "sensor_msgs/msg/CameraInfo":
            entry.update({"width": msg.width, "height": msg.height, "k": list(msg.k)})
        index.append(entry)
    with open(os.path.join(out, "index.json"), "w") as f:
        json.dump(index, f, indent=1)


if __name__ == "__main__":
    if len(sys.argv) >= 4 and sys.argv[1] == "write":
        flags = sys.argv[4:]
        width = int(flags[flags.index("--info-width") + 1]) if "--info-width" in flags else None
        chunk = int(flags[flags.index("--chunk-size") + 1]) if "--chunk-size" in flags else 1 << 20
        write(sys.argv[2], sys.argv[3], "--compressed" in flags, "--no-tf" in flags,
              "--inf-scans" in flags, width, chunk, "--lz4" in flags)
    elif len(sys.argv) == 4 and sys.argv[1] == "read":
        read(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)
