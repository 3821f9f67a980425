#!/usr/bin/env python3
"""Independent DDS peer for testing `depthfuse ros` (Eclipse Cyclone DDS, Python binding).

It plays a ROS 2 MCAP bag into DDS the way a ROS 2 graph would (plain CDR, ROS 2 type and
topic names, sensor QoS), listens to the node's outputs, and writes what it saw to a folder.
Nothing here shares code with the Rust node: the message types are declared below from the
ROS 2 (Jazzy) .msg files and the bag's CDR bytes are decoded with Cyclone's own decoder, so a
layout mistake on either side shows up as a mismatch instead of cancelling out.

Usage:
    .venv/bin/python tests/support/dds_peer.py --bag REC.mcap --out DIR [options]

    --domain D        DDS domain (default: $ROS_DOMAIN_ID, else 0)
    --topics LIST     comma-separated bag topics to play (default:
                      /camera/image_raw,/camera/camera_info,/scan,/tf_static; a
                      sensor_msgs/CompressedImage topic such as /camera/image_raw/compressed
                      may be named too). /synth/depth (ground truth) is never played by default.
    --namespace NS    the node's output prefix (default /depthfuse): NS/depth, NS/depth_std,
                      NS/sparse (Image 32FC1) and NS/camera_info (CameraInfo)
    --speed X         playback speed: wall spacing = log-time spacing / X (default 1.0)
    --repeat N        play the sensor sequence N times, stamps unchanged (default 1)
    --max-frames K    stop after K images (all repeats together)
    --inject-bad      after the 10th good image, publish bad messages (see INJECTION below)
    --wait-match S    wait up to S s for the node to match before playing (default 20)
    --linger S        keep listening S s after the last message (default 3)
    --outputs LIST    the node's outputs to subscribe to (default: all four); an output nobody
                      subscribes to costs the node nothing
    --localhost       loopback only, no multicast (for a node run with
                      ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)

The first Image (or CompressedImage) topic in --topics is "the camera": --max-frames counts
its messages, latencies are measured against it, --inject-bad imitates it.

QoS (as the ROS 2 presets): sensor writers best effort, keep last 5, volatile; /tf_static
reliable, transient local, keep last 1, published once before any sensor message; the
output readers reliable, keep last 10, volatile (so a best-effort output writer will NOT
match). Every writer and reader uses XCDR1 (`use_cdrv0_representation`), ROS 2's encoding.

Before playing, every sensor writer must see a matched subscription and the depth reader a
matched publication, else exit 3 (after writing summary.json with what is known).

INJECTION (--inject-bad), once, in the first repeat, between the 10th and the 11th good camera
image, ~100 ms apart in wall time, each with its own stamp strictly between those two images'
stamps (a good frame's stamp is never reused). In order:
    unknown_encoding             Image with encoding "yuv420_unknown", otherwise valid
    short_data                   Image whose data is half of step*height
    camera_info_size             CameraInfo with width/height halved, stamped like the next
    image_after_bad_camera_info  a valid Image (the last good image's pixels)
    camera_info_restore          the last good CameraInfo, stamped 1 ns after that image
    scan_no_returns              LaserScan with all ranges +inf, stamped 1 ms after the next
    image_near_bad_scan          a valid Image, stamped where it is farthest from any good
                                 scan the window allows (scans are 15 Hz, so ~33 ms at most)
The playback clock is paused during the injection, so later frames keep their spacing.

OUTPUTS in DIR (JSON written atomically, via a temp file and a rename):
    played.jsonl    a line per published message: topic, kind (image|camera_info|scan|tf),
                    stamp_sec, stamp_nanosec, t_pub_mono, t_pub_wall (taken just before the
                    write call), bytes (CDR payload, encapsulation header included), repeat
                    (1-based), injected
    received.jsonl  a line per received output: topic, stamp_sec, stamp_nanosec, frame_id,
                    t_recv_mono, t_recv_wall (taken when the sample was taken) and
                    for images: encoding, width, height, step, is_bigendian, file: the relative
                      path data/NAME_SEC.NANOSEC.f32 (NAME = last topic element, NANOSEC nine
                      digits) of the raw little-endian float32 data (a second sample with the
                      same name and stamp, e.g. from --repeat, gets _2, _3... before .f32;
                      file is null when the encoding is not 32FC1);
                    for CameraInfo: width, height, k, d, p, distortion_model (no file)
    injected.json   with --inject-bad: [{kind, topic, stamp_sec, stamp_nanosec}, ...]
    summary.json    played/received counts per topic, matched counts (at start and end),
                    domain, depth latency (t_recv_mono of each depth minus t_pub_mono of the
                    latest camera image published with its stamp before it arrived: so each
                    repeat is matched to its own publication) as p50/p95/max ms, the depth
                    rate in Hz ((n-1) / span between the first and last depth received; the
                    span includes the injection pause and the gaps between repeats),
                    depth_missing (camera stamps published but never received as depth),
                    status (ok | match_timeout | interrupted), injected (count) and, with
                    --inject-bad, injected_image_to_good_scan_ms

Exit codes: 0 ok; 2 bad input (missing bag, unknown topic, a message that does not decode);
3 the node did not match within --wait-match; 130 interrupted (outputs still written).

Cyclone DDS configuration: if CYCLONEDDS_URI is unset, this script sets it to ask for a 4 MB
socket receive buffer (Internal/SocketReceiveBufferSize max="4MB"; min stays "default" so a
host with a smaller net.core.rmem_max still runs). A 640x480 rgb8 image is ~900 KB, i.e.
hundreds of UDP fragments, and Cyclone's default buffer can overflow on a burst. Set
CYCLONEDDS_URI yourself to override. No network is used beyond DDS on the local host/LAN.
"""

import argparse
import json
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, replace

# Must be set before Cyclone creates a domain (it reads the variable then); see the header.
if not os.environ.get("CYCLONEDDS_URI"):
    os.environ["CYCLONEDDS_URI"] = (
        "<CycloneDDS><Domain Id=\"any\"><Internal>"
        "<SocketReceiveBufferSize min=\"default\" max=\"4MB\"/>"
        "</Internal></Domain></CycloneDDS>"
    )

from cyclonedds.core import ReadCondition, SampleState, ViewState, InstanceState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl._machinery import BytesMachine, PlainCdrV2SequenceOfPrimitiveMachine
from cyclonedds.idl.types import array, float32, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


class PeerError(Exception):
    """A user-facing error: printed as one line, exit code 2 (or .code)."""

    def __init__(self, msg, code=2):
        super().__init__(msg)
        self.code = code


# ---------------------------------------------------------------------------------------------
# ROS 2 message types (Jazzy .msg field order), under the DDS names rosidl gives them.

@dataclass
class Time(IdlStruct, typename="builtin_interfaces.msg.dds_.Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs.msg.dds_.Header_"):
    stamp: Time
    frame_id: str


# ROS 2's graph (rmw_dds_common, Iron and later: 16-byte GIDs), on the topic ros_discovery_info.
@dataclass
class Gid(IdlStruct, typename="rmw_dds_common.msg.dds_.Gid_"):
    data: array[uint8, 16]


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common.msg.dds_.NodeEntitiesInfo_"):
    node_namespace: str
    node_name: str
    reader_gid_seq: sequence[Gid]
    writer_gid_seq: sequence[Gid]


@dataclass
class ParticipantEntitiesInfo(IdlStruct,
                              typename="rmw_dds_common.msg.dds_.ParticipantEntitiesInfo_"):
    gid: Gid
    node_entities_info_seq: sequence[NodeEntitiesInfo]


@dataclass
class Image(IdlStruct, typename="sensor_msgs.msg.dds_.Image_"):
    header: Header
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs.msg.dds_.CompressedImage_"):
    header: Header
    format: str
    data: sequence[uint8]


@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs.msg.dds_.RegionOfInterest_"):
    x_offset: uint32
    y_offset: uint32
    height: uint32
    width: uint32
    do_rectify: bool


@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs.msg.dds_.CameraInfo_"):
    header: Header
    height: uint32
    width: uint32
    distortion_model: str
    d: sequence[float64]
    k: array[float64, 9]
    r: array[float64, 9]
    p: array[float64, 12]
    binning_x: uint32
    binning_y: uint32
    roi: RegionOfInterest


@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs.msg.dds_.LaserScan_"):
    header: Header
    angle_min: float32
    angle_max: float32
    angle_increment: float32
    time_increment: float32
    scan_time: float32
    range_min: float32
    range_max: float32
    ranges: sequence[float32]
    intensities: sequence[float32]


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs.msg.dds_.Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs.msg.dds_.Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Transform(IdlStruct, typename="geometry_msgs.msg.dds_.Transform_"):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs.msg.dds_.TransformStamped_"):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs.msg.dds_.TFMessage_"):
    transforms: sequence[TransformStamped]


def _use_bytes_machine(cls, name):
    """Make the sequence<uint8> field `name` (de)serialize as Python `bytes`.

    The binding turns sequence[uint8] into a list of ints (~80 ms per 640x480 image); its
    BytesMachine reads/writes the same wire format (uint32 length, raw octets) in ~2 ms.
    A plain `bytes` annotation would select it, but the binding cannot build an XTypes type
    object for `bytes`, so topic creation fails; hence the field stays sequence[uint8] (so
    the advertised type is right) and only its machine is swapped, in both XCDR1 and XCDR2
    machines. The assertion catches a binding upgrade that changes these internals.
    """
    cls.__idl__.populate()
    for machine in (cls.__idl__.v1_machine, cls.__idl__.v2_machine):
        old = machine.members_machines[name]
        assert isinstance(old, PlainCdrV2SequenceOfPrimitiveMachine) and old.size == 1, old
        machine.members_machines[name] = BytesMachine()


_use_bytes_machine(Image, "data")
_use_bytes_machine(CompressedImage, "data")

SCHEMAS = {  # bag schema name -> (type, kind in played.jsonl)
    "sensor_msgs/msg/Image": (Image, "image"),
    "sensor_msgs/msg/CompressedImage": (CompressedImage, "image"),
    "sensor_msgs/msg/CameraInfo": (CameraInfo, "camera_info"),
    "sensor_msgs/msg/LaserScan": (LaserScan, "scan"),
    "tf2_msgs/msg/TFMessage": (TFMessage, "tf"),
}

SCHEMAS_KIND = {cls: kind for cls, kind in SCHEMAS.values()}

DEFAULT_TOPICS = "/camera/image_raw,/camera/camera_info,/scan,/tf_static"

# ROS 2 speaks plain CDR (XCDR1); Cyclone's Python writers default to XCDR2 otherwise.
XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
QOS_SENSOR = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5),
                 Policy.Durability.Volatile, XCDR1)
QOS_TF_STATIC = Qos(Policy.Reliability.Reliable(duration(seconds=1)),
                    Policy.Durability.TransientLocal, Policy.History.KeepLast(1), XCDR1)
QOS_OUTPUT = Qos(Policy.Reliability.Reliable(duration(seconds=1)),
                 Policy.History.KeepLast(10), Policy.Durability.Volatile, XCDR1)

CDR_LE = b"\x00\x01\x00\x00"


# ---------------------------------------------------------------------------------------------
# Small helpers

def stamp_ns(msg):
    """Header stamp of a message in integer nanoseconds (None for TFMessage)."""
    h = getattr(msg, "header", None)
    return None if h is None else h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def ns_to_time(ns):
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def restamp(msg, ns):
    return replace(msg, header=replace(msg.header, stamp=ns_to_time(ns)))


def write_atomic(path, text):
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def write_json(path, obj):
    write_atomic(path, json.dumps(obj, indent=2) + "\n")


def write_jsonl(path, rows):
    write_atomic(path, "".join(json.dumps(r) + "\n" for r in rows))


def percentile(sorted_vals, q):
    """Linear-interpolated percentile of an already sorted list (q in 0..100)."""
    if not sorted_vals:
        return None
    pos = (len(sorted_vals) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    return sorted_vals[lo] + (sorted_vals[hi] - sorted_vals[lo]) * (pos - lo)


# ---------------------------------------------------------------------------------------------
# Bag reading

@dataclass
class BagMsg:
    topic: str
    kind: str
    log_time: int       # ns, the bag's log time (pacing)
    msg: object         # decoded IdlStruct
    nbytes: int         # CDR payload size as in the bag


def load_bag(path, topics):
    """Decode every message of `topics` with the IdlStructs above, in log-time order."""
    if not os.path.isfile(path):
        raise PeerError(f"bag not found: {path}")
    try:
        from mcap.reader import make_reader
    except ImportError:
        raise PeerError("the `mcap` package is missing from this Python (pip install mcap)")

    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
        except Exception as e:
            raise PeerError(f"{path}: not a readable MCAP file ({e})")
        if summary is None:
            raise PeerError(f"{path}: MCAP file has no summary section")
        by_topic = {}
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            by_topic[ch.topic] = (ch, schema.name if schema else "")
        types = {}
        for t in topics:
            if t not in by_topic:
                known = ", ".join(sorted(by_topic))
                raise PeerError(f"topic {t} is not in {path} (it has: {known})")
            ch, schema_name = by_topic[t]
            if ch.message_encoding != "cdr":
                raise PeerError(f"topic {t} in {path}: encoding {ch.message_encoding!r}, "
                                f"expected cdr")
            if schema_name not in SCHEMAS:
                raise PeerError(f"topic {t} in {path}: schema {schema_name!r} is not supported "
                                f"(supported: {', '.join(SCHEMAS)})")
            types[t] = SCHEMAS[schema_name]

        out, index = [], {t: 0 for t in topics}
        for _schema, ch, m in reader.iter_messages(topics=list(topics), log_time_order=True):
            cls, kind = types[ch.topic]
            i = index[ch.topic]
            index[ch.topic] += 1
            out.append(BagMsg(ch.topic, kind, m.log_time, decode(cls, m.data, ch.topic, i),
                              len(m.data)))
    return out, {t: types[t][0] for t in topics}


def decode(cls, data, topic, i):
    """Decode CDR bytes; check they re-encode to the same bytes, so the field layout is right."""
    where = f"message #{i} (0-based) on {topic} ({cls.__idl__.idl_transformed_typename})"
    try:
        msg = cls.deserialize(data)
    except Exception as e:
        raise PeerError(f"cannot decode {where}: {type(e).__name__}: {e}")
    if data[:4] == CDR_LE:
        again = msg.serialize(use_version_2=False)
        # Compare the body: byte 3 of the header may carry a padding count, tails may be padded.
        body, rest = data[4:len(again)], data[len(again):]
        if again[4:] != body or rest.strip(b"\0"):
            raise PeerError(f"{where} does not decode cleanly: re-encoding it does not give "
                            f"the bag's bytes back (truncated, or not the declared layout)")
    return msg


# ---------------------------------------------------------------------------------------------
# Output recording (reader thread)

class Recorder:
    def __init__(self, participant, namespace, out_dir, outputs):
        self.out_dir = out_dir
        self.rows = []
        self.counts = {}
        self.names_used = {}
        self.lock = threading.Lock()
        self.stop = threading.Event()
        os.makedirs(os.path.join(out_dir, "data"), exist_ok=True)
        self.readers = {}
        kinds = {"depth": Image, "depth_std": Image, "sparse": Image, "camera_info": CameraInfo}
        for name in outputs:
            if name not in kinds:
                raise PeerError(f"--outputs: unknown output `{name}` (known: {', '.join(kinds)})")
            cls = kinds[name]
            ros = f"{namespace}/{name}"
            topic = Topic(participant, "rt" + ros, cls)
            self.readers[ros] = DataReader(participant, topic, qos=QOS_OUTPUT)
            self.counts[ros] = 0
        self.depth_topic = f"{namespace}/depth"
        # The nodes other participants announce (transient local: heard however late we join).
        self.discovery = DataReader(
            participant, Topic(participant, "ros_discovery_info", ParticipantEntitiesInfo),
            qos=QOS_TF_STATIC)
        self.waitset = WaitSet(participant)
        self.conditions = {}
        for ros, r in self.readers.items():
            c = ReadCondition(r, SampleState.Any | ViewState.Any | InstanceState.Any)
            self.waitset.attach(c)
            self.conditions[ros] = c
        self.thread = threading.Thread(target=self._run, name="dds-reader", daemon=True)

    def start(self):
        self.thread.start()

    def finish(self):
        self.stop.set()
        self.thread.join(timeout=5)

    def matched(self):
        return {ros: len(r.get_matched_publications()) for ros, r in self.readers.items()}

    def ros_nodes(self):
        """The ROS 2 nodes announced on ros_discovery_info: namespace, name, reader and writer
        counts."""
        nodes = []
        for info in self.discovery.read(N=64):
            if not isinstance(info, ParticipantEntitiesInfo):
                continue
            for n in info.node_entities_info_seq:
                nodes.append({"namespace": n.node_namespace, "name": n.node_name,
                              "readers": len(n.reader_gid_seq), "writers": len(n.writer_gid_seq),
                              "participant_gid": bytes(info.gid.data).hex()})
        return nodes

    def _run(self):
        while not self.stop.is_set():
            self.waitset.wait(duration(milliseconds=100))
            for ros, r in self.readers.items():
                while True:
                    samples = r.take(N=16, condition=self.conditions[ros])
                    if not samples:
                        break
                    t_mono, t_wall = time.monotonic(), time.time()
                    for s in samples:
                        # Unregister/dispose notices (the node going away) carry no data.
                        if isinstance(s, (Image, CameraInfo)):
                            self._record(ros, s, t_mono, t_wall)

    def _record(self, ros, s, t_mono, t_wall):
        row = {"topic": ros, "stamp_sec": s.header.stamp.sec,
               "stamp_nanosec": s.header.stamp.nanosec, "frame_id": s.header.frame_id}
        if isinstance(s, Image):
            row.update(encoding=s.encoding, width=s.width, height=s.height, step=s.step,
                       is_bigendian=s.is_bigendian, t_recv_mono=t_mono, t_recv_wall=t_wall,
                       file=self._save_f32(ros, s))
        else:
            row.update(width=s.width, height=s.height, k=list(s.k), d=list(s.d), p=list(s.p),
                       distortion_model=s.distortion_model, t_recv_mono=t_mono,
                       t_recv_wall=t_wall)
        with self.lock:
            self.rows.append(row)
            self.counts[ros] += 1

    def _save_f32(self, ros, s):
        if s.encoding != "32FC1":
            return None
        base = f"{ros.rsplit('/', 1)[-1]}_{s.header.stamp.sec}.{s.header.stamp.nanosec:09d}"
        n = self.names_used.get(base, 0) + 1
        self.names_used[base] = n
        rel = f"data/{base}.f32" if n == 1 else f"data/{base}_{n}.f32"
        data = s.data
        if s.is_bigendian:  # keep the files little-endian whatever the sender did
            import numpy as np
            data = np.frombuffer(data[:len(data) // 4 * 4], dtype=">f4").astype("<f4").tobytes()
        with open(os.path.join(self.out_dir, rel), "wb") as f:
            f.write(data)
        return rel

    def snapshot(self):
        with self.lock:
            return list(self.rows), dict(self.counts)


# ---------------------------------------------------------------------------------------------
# Playback

class Player:
    def __init__(self, participant, types, speed):
        self.speed = speed
        self.writers = {}
        for t, cls in types.items():
            qos = QOS_TF_STATIC if cls is TFMessage else QOS_SENSOR
            w = DataWriter(participant, Topic(participant, "rt" + t, cls), qos=qos)
            # The binding picks the encoding from the writer's QoS; make sure it is XCDR1.
            if getattr(w, "_use_version_2", False) is not False:
                raise PeerError(f"writer for {t} would not use XCDR1 (binding changed?)")
            self.writers[t] = w
        self.played = []
        self.inject_plan = None

    def matched(self):
        return {t: len(w.get_matched_subscriptions()) for t, w in self.writers.items()}

    def publish(self, topic, kind, msg, nbytes, repeat, injected=False):
        ns = stamp_ns(msg)
        t_mono, t_wall = time.monotonic(), time.time()
        self.writers[topic].write(msg)
        self.played.append({
            "topic": topic, "kind": kind,
            "stamp_sec": None if ns is None else ns // 1_000_000_000,
            "stamp_nanosec": None if ns is None else ns % 1_000_000_000,
            "t_pub_mono": t_mono, "t_pub_wall": t_wall, "bytes": nbytes,
            "repeat": repeat, "injected": injected})


def sleep_until(t_mono):
    while True:
        dt = t_mono - time.monotonic()
        if dt <= 0:
            return
        time.sleep(min(dt, 0.05))


def plan_injection(good_prev, good_next, scan_stamps):
    """Pick the injected stamps (ns) strictly between two good image stamps.

    image_near_bad_scan goes where it is farthest from every good scan (the bad scan 1 ms
    after it), the other stamps are spread over the rest of the window, each >= 1 ms from
    those two and never on a good stamp.
    """
    ms = 1_000_000
    lo, hi = good_prev + ms, good_next - 2 * ms
    if hi <= lo:
        raise PeerError("--inject-bad: the 10th and 11th images are < 3 ms apart")
    best, best_d = lo, -1
    for t in range(lo, hi + 1, 100_000):  # 0.1 ms grid
        d = min((min(abs(t - g), abs(t + ms - g)) for g in scan_stamps), default=1 << 62)
        if d > best_d:
            best, best_d = t, d
    e_img, e_scan = best, best + ms
    others = []
    for k in range(1, 16):
        t = good_prev + (good_next - good_prev) * k // 16
        if all(abs(t - x) >= ms for x in [e_img, e_scan] + others) and t + 1 < good_next:
            others.append(t)
    if len(others) < 3:
        raise PeerError("--inject-bad: no room for the injected stamps between two images")
    a, b, d = others[:3]
    return {"a": a, "b": b, "d": d, "e_img": e_img, "e_scan": e_scan,
            "e_gap_ms": best_d / ms}


def inject(player, plan, cam_topic, info_topic, scan_topic, last_img, last_info, last_scan):
    """Publish the bad messages ~100 ms apart; return the injected.json list."""
    half = len(last_img.data) // 2
    bad_info = replace(restamp(last_info, plan["d"]),
                       width=last_info.width // 2, height=last_info.height // 2)
    no_returns = replace(restamp(last_scan, plan["e_scan"]),
                         ranges=[math.inf] * len(last_scan.ranges),
                         intensities=[0.0] * len(last_scan.intensities))
    steps = [
        ("unknown_encoding", cam_topic, "image",
         replace(restamp(last_img, plan["a"]), encoding="yuv420_unknown")),
        ("short_data", cam_topic, "image",
         replace(restamp(last_img, plan["b"]), data=last_img.data[:half])),
        ("camera_info_size", info_topic, "camera_info", bad_info),
        ("image_after_bad_camera_info", cam_topic, "image", restamp(last_img, plan["d"])),
        ("camera_info_restore", info_topic, "camera_info", restamp(last_info, plan["d"] + 1)),
        ("scan_no_returns", scan_topic, "scan", no_returns),
        ("image_near_bad_scan", cam_topic, "image", restamp(last_img, plan["e_img"])),
    ]
    done = []
    for kind, topic, mkind, msg in steps:
        time.sleep(0.1)
        player.publish(topic, mkind, msg, len(msg.serialize(use_version_2=False)), 1,
                       injected=True)
        ns = stamp_ns(msg)
        done.append({"kind": kind, "topic": topic, "stamp_sec": ns // 1_000_000_000,
                     "stamp_nanosec": ns % 1_000_000_000})
    time.sleep(0.1)
    return done


def play(args, player, msgs, cam_topic, info_topic, scan_topic, injected_out):
    sensors = [m for m in msgs if m.kind != "tf"]
    if not sensors:
        return
    img_times = sorted({m.log_time for m in sensors if m.topic == cam_topic})
    gaps = sorted(b - a for a, b in zip(img_times, img_times[1:]) if b > a)
    repeat_gap = gaps[len(gaps) // 2] if gaps else 33_333_333  # one frame between repeats
    good_stamps = [stamp_ns(m.msg) for m in sensors if m.topic == cam_topic]
    scan_stamps = [stamp_ns(m.msg) for m in sensors if m.topic == scan_topic]

    t0_log = sensors[0].log_time
    span = sensors[-1].log_time - t0_log
    base = time.monotonic() + 0.05
    images = 0
    last = {}
    for rep in range(1, args.repeat + 1):
        rep_base = base + (rep - 1) * (span + repeat_gap) / 1e9 / args.speed
        for m in sensors:
            if m.topic == cam_topic and args.inject_bad and rep == 1 and images == 10 \
                    and not injected_out:
                if not all(t in last for t in (info_topic, scan_topic)):
                    raise PeerError("--inject-bad: no CameraInfo or scan played before the "
                                    "11th image, nothing to imitate")
                plan = plan_injection(good_stamps[9], stamp_ns(m.msg), scan_stamps)
                player.inject_plan = plan
                paused = time.monotonic()
                injected_out.extend(inject(player, plan, cam_topic, info_topic, scan_topic,
                                           last[cam_topic], last[info_topic],
                                           last[scan_topic]))
                shift = time.monotonic() - paused
                base += shift
                rep_base += shift
            sleep_until(rep_base + (m.log_time - t0_log) / 1e9 / args.speed)
            player.publish(m.topic, m.kind, m.msg, m.nbytes, rep)
            last[m.topic] = m.msg
            if m.topic == cam_topic:
                images += 1
                if args.max_frames is not None and images >= args.max_frames:
                    return


# ---------------------------------------------------------------------------------------------
# Summary

def summarize(args, domain, player, recorder, matched_start, cam_topic, status):
    rows, rcounts = recorder.snapshot()
    played = player.played if player else []
    pcounts = {}
    for p in played:
        pcounts[p["topic"]] = pcounts.get(p["topic"], 0) + 1
    pub_by_stamp = {}
    for p in played:
        if p["topic"] == cam_topic:
            pub_by_stamp.setdefault((p["stamp_sec"], p["stamp_nanosec"]), []).append(
                p["t_pub_mono"])
    lat, unmatched, depth_t = [], 0, []
    for r in rows:
        if r["topic"] != recorder.depth_topic:
            continue
        depth_t.append(r["t_recv_mono"])
        # The latest publication of that stamp before arrival: per repeat when stamps repeat.
        pubs = [t for t in pub_by_stamp.get((r["stamp_sec"], r["stamp_nanosec"]), [])
                if t <= r["t_recv_mono"]]
        if pubs:
            lat.append((r["t_recv_mono"] - max(pubs)) * 1000.0)
        else:
            unmatched += 1
    lat.sort()
    got = {(r["stamp_sec"], r["stamp_nanosec"]) for r in rows if r["topic"] == recorder.depth_topic}
    rate = None
    if len(depth_t) >= 2 and max(depth_t) > min(depth_t):
        rate = (len(depth_t) - 1) / (max(depth_t) - min(depth_t))
    return {
        "status": status,
        "domain": domain,
        "bag": os.path.abspath(args.bag),
        "topics": args.topic_list,
        "namespace": args.namespace,
        "speed": args.speed,
        "repeat": args.repeat,
        "played": pcounts,
        "received": rcounts,
        "matched_start": matched_start,
        "matched_end": {"writers": player.matched() if player else {},
                        "readers": recorder.matched()},
        "camera_topic": cam_topic,
        "depth_latency_ms": {"count": len(lat), "unmatched": unmatched,
                             "p50": percentile(lat, 50), "p95": percentile(lat, 95),
                             "max": lat[-1] if lat else None},
        "depth_rate_hz": rate,
        # Camera stamps published (good or injected) that never came back as depth.
        "depth_missing": sorted(set(pub_by_stamp) - got),
        "ros_nodes": recorder.ros_nodes(),
    }


# ---------------------------------------------------------------------------------------------

def parse_args(argv):
    p = argparse.ArgumentParser(description="Cyclone DDS peer for testing `depthfuse ros`.")
    p.add_argument("--bag", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--domain", type=int, default=None)
    p.add_argument("--topics", default=DEFAULT_TOPICS)
    p.add_argument("--namespace", default="/depthfuse")
    p.add_argument("--localhost", action="store_true",
                   help="discovery and traffic on the loopback interface only (a node run with "
                        "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)")
    p.add_argument("--outputs", default="depth,depth_std,sparse,camera_info",
                   help="the node's outputs to subscribe to (an output nobody subscribes to "
                        "costs the node no traffic): any of depth, depth_std, sparse, camera_info")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--inject-bad", action="store_true")
    p.add_argument("--wait-match", type=float, default=20.0)
    p.add_argument("--linger", type=float, default=3.0)
    a = p.parse_args(argv)
    if a.speed <= 0 or a.repeat < 1 or (a.max_frames is not None and a.max_frames < 1):
        p.error("--speed must be > 0, --repeat and --max-frames >= 1")
    a.topic_list = [t.strip() for t in a.topics.split(",") if t.strip()]
    if not a.topic_list:
        p.error("--topics is empty")
    a.namespace = "/" + a.namespace.strip("/") if a.namespace.strip("/") else ""
    return a


def main(argv=None):
    args = parse_args(argv)
    if args.domain is not None:
        domain = args.domain
    else:
        env = os.environ.get("ROS_DOMAIN_ID", "").strip()
        try:
            domain = int(env) if env else 0
        except ValueError:
            raise PeerError(f"ROS_DOMAIN_ID={env!r} is not a number")

    msgs, types = load_bag(args.bag, args.topic_list)
    kinds = {t: SCHEMAS_KIND[cls] for t, cls in types.items()}
    cam_topic = next((t for t in args.topic_list if kinds[t] == "image"), None)
    info_topic = next((t for t in args.topic_list if kinds[t] == "camera_info"), None)
    scan_topic = next((t for t in args.topic_list if kinds[t] == "scan"), None)
    if args.inject_bad and not (cam_topic and types[cam_topic] is Image and info_topic
                                and scan_topic):
        raise PeerError("--inject-bad needs an Image, a CameraInfo and a LaserScan topic")
    if args.inject_bad and sum(1 for m in msgs if m.topic == cam_topic) < 11:
        raise PeerError("--inject-bad needs at least 11 images in the bag")

    os.makedirs(args.out, exist_ok=True)
    if args.localhost:
        # This host only, as ROS 2's rmw_cyclonedds configures ROS_AUTOMATIC_DISCOVERY_RANGE=
        # LOCALHOST: the loopback interface, no multicast, the local host as the one peer.
        os.environ["CYCLONEDDS_URI"] = (
            "<CycloneDDS><Domain Id=\"any\"><General><Interfaces>"
            "<NetworkInterface address=\"127.0.0.1\"/></Interfaces>"
            "<AllowMulticast>false</AllowMulticast></General>"
            "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
            "<Peers><Peer address=\"localhost\"/></Peers></Discovery>"
            "<Internal><SocketReceiveBufferSize min=\"default\" max=\"4MB\"/></Internal>"
            "</Domain></CycloneDDS>"
        )
    participant = DomainParticipant(domain)
    recorder = Recorder(participant, args.namespace, args.out,
                        [o.strip() for o in args.outputs.split(",") if o.strip()])
    player = Player(participant, types, args.speed)
    recorder.start()

    # Wait for the node: sensor writers matched by its subscriptions, every output reader by
    # its writer (a node sends some outputs only to subscribers it has matched).
    sensor_topics = [t for t in types if types[t] is not TFMessage]
    deadline = time.monotonic() + args.wait_match
    while True:
        mw, mr = player.matched(), recorder.matched()
        missing = [t for t in sensor_topics if mw[t] == 0]
        missing += [t + " (publisher)" for t, n in mr.items() if n == 0]
        if not missing or time.monotonic() >= deadline:
            break
        time.sleep(0.1)
    matched_start = {"writers": mw, "readers": mr}
    if missing:
        recorder.finish()
        write_jsonl(os.path.join(args.out, "played.jsonl"), [])
        write_jsonl(os.path.join(args.out, "received.jsonl"), recorder.snapshot()[0])
        write_json(os.path.join(args.out, "summary.json"),
                   summarize(args, domain, player, recorder, matched_start, cam_topic,
                             "match_timeout"))
        raise PeerError(f"no match within {args.wait_match:g} s on domain {domain}: "
                        f"{', '.join(missing)}", code=3)

    # Static transforms first, and give the reliable writer a moment to get them acknowledged.
    tf_msgs = [m for m in msgs if m.kind == "tf"]
    for m in tf_msgs:
        player.publish(m.topic, m.kind, m.msg, m.nbytes, 1)
    if tf_msgs:
        player.writers[tf_msgs[0].topic].wait_for_acks(duration(seconds=1))

    injected, status = [], "ok"
    try:
        play(args, player, msgs, cam_topic, info_topic, scan_topic, injected)
        time.sleep(args.linger)
    except KeyboardInterrupt:  # still write what was seen
        status = "interrupted"
    recorder.finish()

    if args.inject_bad and not injected and status == "ok":
        print("dds_peer: note: fewer than 11 images played, nothing injected", file=sys.stderr)
    rows, _ = recorder.snapshot()
    write_jsonl(os.path.join(args.out, "played.jsonl"), player.played)
    write_jsonl(os.path.join(args.out, "received.jsonl"), rows)
    if args.inject_bad:
        write_json(os.path.join(args.out, "injected.json"), injected)
    s = summarize(args, domain, player, recorder, matched_start, cam_topic, status)
    s["injected"] = len(injected)
    if player.inject_plan:  # how far image_near_bad_scan is from the nearest good scan
        s["injected_image_to_good_scan_ms"] = player.inject_plan["e_gap_ms"]
    write_json(os.path.join(args.out, "summary.json"), s)
    lat = s["depth_latency_ms"]
    fmt = lambda v: "-" if v is None else f"{v:.1f}"
    print(f"dds_peer: domain {domain}: played {sum(s['played'].values())} msgs "
          f"({s['played'].get(cam_topic, 0)} images), received "
          f"{s['received'].get(recorder.depth_topic, 0)} depth, latency p50 {fmt(lat['p50'])} "
          f"p95 {fmt(lat['p95'])} max {fmt(lat['max'])} ms, depth rate "
          f"{fmt(s['depth_rate_hz'])} Hz" + (f", {len(injected)} injected" if injected else ""))
    return 0 if status == "ok" else 130


if __name__ == "__main__":
    try:
        sys.exit(main())
    except PeerError as e:
        print(f"dds_peer: error: {e}", file=sys.stderr)
        sys.exit(e.code)
    except KeyboardInterrupt:
        sys.exit(130)
