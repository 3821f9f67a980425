#!/usr/bin/env bash
# The live node's check as a robot would run it: `depthfuse ros --transform` in a fresh
# ROS_DOMAIN_ID, fed by an independent DDS peer (Cyclone DDS, Python: tests/support/dds_peer.py)
# that plays a 640x480 recording with camera and LIDAR at 15 Hz (a synthetic 30 Hz bag with a
# 30 Hz LIDAR, played at half speed, four times) and subscribes to the depth and CameraInfo.
# Prints the node's and the peer's figures and checks them against a robot's needs: 10 frames/s
# or more of depth, and a 95th percentile latency from the image's arrival to its depth's
# publication of 150 ms or less.
#
#   bash scripts/ros_check.sh [OUT] [--localhost]
#
# OUT (default out/ros_check) keeps the recording, the node's log and summary and the peer's
# files. --localhost keeps both on the loopback interface (ROS_AUTOMATIC_DISCOVERY_RANGE=
# LOCALHOST). Nothing else should run on the machine meanwhile. Needs `make build` and
# `make setup` (the venv's cyclonedds).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/ros_check}
localhost=${2:-}
bin=${DEPTHFUSE_BIN:-target/release/depthfuse}
python=.venv/bin/python
[ -x "$bin" ] || { echo "ros_check: $bin missing: run make build" >&2; exit 2; }
"$python" -c "import cyclonedds" 2>/dev/null || { echo "ros_check: no cyclonedds in .venv: run make setup" >&2; exit 2; }
mkdir -p "$out"
rec="$out/rec.mcap"
if [ ! -f "$rec" ]; then
  "$bin" synth --kind indoor --size 480x640 --count 60 --bag --lidar-hz 30 --out "$rec"
fi
domain=$(( 150 + $$ % 80 ))
peer_args=()
if [ "$localhost" = --localhost ]; then
  export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
  peer_args=(--localhost)
else
  unset ROS_AUTOMATIC_DISCOVERY_RANGE ROS_LOCALHOST_ONLY
fi
export ROS_DOMAIN_ID=$domain
rm -rf "$out/peer"
echo "ros_check: domain $domain, $(lscpu | sed -n 's/^Model name: *//p'), $(grep -o -m1 'avx512_bf16' /proc/cpuinfo || echo 'no avx512_bf16')"
"$bin" ros --image-topic /camera/image_raw --camera-info-topic /camera/camera_info \
  --scan-topic /scan --transform "$out/rec.laser_to_camera.yaml" --duration 25 \
  --summary "$out/node.json" 2> "$out/node.log" &
node=$!
"$python" tests/support/dds_peer.py --bag "$rec" --out "$out/peer" --speed 0.5 --repeat 4 \
  --topics /camera/image_raw,/camera/camera_info,/scan --outputs depth,camera_info "${peer_args[@]}"
kill -INT "$node" 2>/dev/null || true
wait "$node"
"$python" - "$out" <<'EOF'
import json, sys
out = sys.argv[1]
node = json.load(open(f"{out}/node.json"))
peer = json.load(open(f"{out}/peer/summary.json"))
rate = peer["depth_rate_hz"]
p95 = node["latency"]["p95_ms"]
c = node["counts"]
print(f"node: {c['completed']} of {c['images']} images completed, {c['dropped']} dropped, "
      f"skipped {c['skipped'] or 0}; arrival to publish p50 {node['latency']['p50_ms']:.0f} ms, "
      f"p95 {p95:.0f} ms; network p50 {node['compute']['p50_ms']:.0f} ms")
e2e = peer["depth_latency_ms"]
print(f"peer: depth at {rate:.1f} Hz; image sent to depth received p50 {e2e['p50']:.0f} ms, "
      f"p95 {e2e['p95']:.0f} ms")
ok = rate >= 10 and p95 <= 150
print("ros_check:", "ok" if ok else "MISSED", "(10 Hz or more, p95 150 ms or less)")
sys.exit(0 if ok else 1)
EOF
