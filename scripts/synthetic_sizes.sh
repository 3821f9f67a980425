#!/usr/bin/env bash
# A model at sizes it was not trained at: held-out synthetic frames (seed 31: neither a training
# seed nor the upsampling tuning seed 7) rendered at the training size and at larger cameras,
# scored for the model (--scale auto) and both classical fills at the planar LIDAR and at 200
# uniform points. Prints a markdown table of RMSE and model / best-classical ratios and writes
# OUT/synthetic_sizes.json.
#
#   bash scripts/synthetic_sizes.sh indoor|outdoor [MODEL] [OUT] [FRAMES] [SCALE]
#
# MODEL defaults to the shipped model of that kind; FRAMES to 24; SCALE to auto.
set -euo pipefail
cd "$(dirname "$0")/.."
kind=${1:?indoor or outdoor}
model=${2:-$kind}
out=${3:-out/synthetic_sizes/$kind}
frames=${4:-24}
scale=${5:-auto}
bin=./target/release/depthfuse
[ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
case $kind in
  indoor) sizes="96x128 240x320 480x640" ;;
  outdoor) sizes="80x256 176x608 352x1216" ;;
  *) echo "kind: indoor or outdoor" >&2; exit 1 ;;
esac
for size in $sizes; do
  data=$out/data_$size
  [ -f "$data/manifest.json" ] || "$bin" synth --kind "$kind" --count "$frames" --seed 31 \
    --size "$size" --val-fraction 1 --out "$data" >/dev/null 2>&1
  "$bin" eval --checkpoint "$model" --data "$data" --sparsifier dataset,uniform:200 \
    --scale "$scale" --out "$out/$size/model" >/dev/null
  for baseline in nearest ipbasic; do
    [ -f "$out/$size/$baseline/metrics.json" ] || "$bin" eval --model "$baseline" --data "$data" \
      --sparsifier dataset,uniform:200 --out "$out/$size/$baseline" >/dev/null
  done
done
python3 - "$out" "$kind" "$model" "$scale" $sizes <<'EOF'
import json, sys
out, kind, model, scale, *sizes = sys.argv[1:]
rows = []
print(f"| {kind} synthetic, seed 31 | input | `{model}` (--scale {scale}) | nearest | IP-Basic | ratio |")
print("|---|---|---|---|---|---|")
for size in sizes:
    s = {m: json.load(open(f"{out}/{size}/{m}/metrics.json"))["sweep"] for m in ["model", "nearest", "ipbasic"]}
    for i, name in enumerate(["planar", "uniform:200"]):
        m, n, b = (s[k][i]["rmse"] for k in ["model", "nearest", "ipbasic"])
        ratio = m / min(n, b)
        print(f"| {size} ({s['model'][i]['images']} frames) | {name} | {m:.3f} | {n:.3f} | {b:.3f} | {ratio:.2f}x |")
        rows.append({"size": size, "input": name, "rmse": {"model": m, "nearest": n, "ipbasic": b},
                     "ratio_to_best_classical": ratio})
json.dump(rows, open(f"{out}/synthetic_sizes.json", "w"), indent=2)
EOF
