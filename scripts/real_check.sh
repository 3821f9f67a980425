#!/usr/bin/env bash
# The real-frames check: every shipped model (or the checkpoints given) and both classical
# baselines on the real RGB-D dev frames, at each frame's native size, at the dataset's planar
# LIDAR line and at 200 and 500 uniform points. Prints a markdown table (mean RMSE in metres, and each
# model's ratio to the better classical fill) and writes OUT/real_check.json.
#
#   bash scripts/real_check.sh REAL_FRAMES [OUT] [ROOMS_MODEL] [STREETS_MODEL] [SCALE]
#
# REAL_FRAMES (required) is a folder of real RGB-D frames with rooms/ and streets/, each a
# dataset in depthfuse's folder format (docs/data.md, "Real frames", says where such frames come
# from). Defaults: out/real_check, the shipped indoor and outdoor models, --scale auto, and the
# models in eval's default precision (auto); PRECISION=fp32 (or bf16) in the environment sets it.
# A model given as `-` skips that kind. Relative paths are from the repository root, where the
# script runs. These few frames are for checking, never for training; their scores are noisy.
set -euo pipefail
usage="usage: bash scripts/real_check.sh REAL_FRAMES [OUT] [ROOMS_MODEL] [STREETS_MODEL] [SCALE]
  REAL_FRAMES: a folder of real RGB-D frames with rooms/ and streets/ in depthfuse's folder
  format (docs/data.md, \"Real frames\")"
[ $# -ge 1 ] && [ -n "$1" ] || { echo "$usage" >&2; exit 2; }
cd "$(dirname "$0")/.."
real=$1
out=${2:-out/real_check}
rooms_model=${3:-indoor}
streets_model=${4:-outdoor}
scale=${5:-auto}
precision=${PRECISION:-auto}
bin=./target/release/depthfuse
[ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
for kind in rooms streets; do
  [ -d "$real/$kind" ] || { echo "$real/$kind: missing (REAL_FRAMES needs rooms/ and streets/; docs/data.md, \"Real frames\")" >&2; exit 1; }
  model=$rooms_model; [ "$kind" = streets ] && model=$streets_model
  [ "$model" = - ] && continue
  "$bin" eval --checkpoint "$model" --data "$real/$kind" --sparsifier dataset,uniform:200,uniform:500 \
    --scale "$scale" --precision "$precision" --out "$out/$kind/model" >/dev/null
  for baseline in nearest ipbasic; do
    "$bin" eval --model "$baseline" --data "$real/$kind" --sparsifier dataset,uniform:200,uniform:500 \
      --out "$out/$kind/$baseline" >/dev/null
  done
done
python3 - "$out" "$rooms_model" "$streets_model" "$scale" "$precision" <<'EOF'
import json, sys
out, rooms_model, streets_model, scale, precision = sys.argv[1:]
rows, table = [], []
print(f"| real frames (native size) | input | model (--scale {scale}) | nearest | IP-Basic | model / best classical |")
print("|---|---|---|---|---|---|")
for kind, model in [("rooms", rooms_model), ("streets", streets_model)]:
    if model == "-":
        continue
    scores = {m: json.load(open(f"{out}/{kind}/{m}/metrics.json"))["sweep"] for m in ["model", "nearest", "ipbasic"]}
    for i, name in enumerate(["planar line", "uniform:200", "uniform:500"]):
        m, n, b = (scores[k][i]["rmse"] for k in ["model", "nearest", "ipbasic"])
        frames = scores["model"][i]["images"]
        ratio = m / min(n, b)
        print(f"| {kind} ({frames} frames), `{model}` | {name} | {m:.3f} | {n:.3f} | {b:.3f} | {ratio:.2f}x |")
        rows.append({"kind": kind, "model": model, "input": name, "frames": frames, "scale": scale, "precision": precision,
                     "rmse": {"model": m, "nearest": n, "ipbasic": b}, "ratio_to_best_classical": ratio})
json.dump(rows, open(f"{out}/real_check.json", "w"), indent=2)
EOF
