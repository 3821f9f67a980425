#!/usr/bin/env bash
# The uncertainty check of a calibrated model: held-out synthetic frames (seed 31, the sizes of
# scripts/synthetic_sizes.sh) and the real dev frames of its kind, at the planar LIDAR and at 200
# and 500 uniform points. Prints a markdown table against the targets (interval coverage, AUSE
# against the distance heuristic's, the pixels kept under the model's max_std and their RMSE
# against the full map's) and writes OUT/uncertainty_check.json.
#
#   bash scripts/uncertainty_check.sh indoor|outdoor MODEL OUT REAL_FRAMES [FRAMES]
#
# REAL_FRAMES (required) is a folder of real RGB-D frames with rooms/ (read for indoor) and
# streets/ (for outdoor) in depthfuse's folder format (docs/data.md, "Real frames"). MODEL and
# OUT may be given as '' for their defaults: the shipped model of that kind and
# out/uncertainty_check/KIND; FRAMES defaults to 24. Relative paths are from the repository root.
set -euo pipefail
usage="usage: bash scripts/uncertainty_check.sh indoor|outdoor MODEL OUT REAL_FRAMES [FRAMES]
  MODEL and OUT may be '' (the shipped model of that kind; out/uncertainty_check/KIND);
  REAL_FRAMES: a folder of real RGB-D frames with rooms/ and streets/ (docs/data.md, \"Real frames\")"
[ $# -ge 4 ] && [ -n "$4" ] || { echo "$usage" >&2; exit 2; }
cd "$(dirname "$0")/.."
kind=${1:?indoor or outdoor}
model=${2:-$kind}
out=${3:-out/uncertainty_check/$kind}
real=$4
frames=${5:-24}
bin=./target/release/depthfuse
[ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
case $kind in
  indoor) sizes="96x128 240x320 480x640"; realkind=rooms ;;
  outdoor) sizes="80x256 176x608 352x1216"; realkind=streets ;;
  *) echo "kind: indoor or outdoor" >&2; exit 1 ;;
esac
sets=""
for size in $sizes; do
  # The same frames as scripts/synthetic_sizes.sh.
  data=out/synthetic_sizes/$kind/data_$size
  [ -f "$data/manifest.json" ] || "$bin" synth --kind "$kind" --count "$frames" --seed 31 \
    --size "$size" --val-fraction 1 --out "$data" >/dev/null 2>&1
  "$bin" eval --checkpoint "$model" --data "$data" --sparsifier dataset,uniform:200,uniform:500 \
    --out "$out/synthetic_$size" >/dev/null
  sets="$sets synthetic_$size"
done
"$bin" eval --checkpoint "$model" --data "$real/$realkind" --sparsifier dataset,uniform:200,uniform:500 \
  --out "$out/real_$realkind" >/dev/null
sets="$sets real_$realkind"
python3 - "$out" "$model" $sets <<'EOF'
import json, sys
out, model, *sets = sys.argv[1:]
rows = []
print(f"| `{model}` | input | cov90 | cov95 | AUSE (network / heuristic) | NLL (network / heuristic) | kept at max_std | kept RMSE / full RMSE |")
print("|---|---|---|---|---|---|---|---|")
for s in sets:
    sweep = json.load(open(f"{out}/{s}/metrics.json"))["sweep"]
    for i, name in enumerate(["planar line", "uniform:200", "uniform:500"]):
        e = sweep[i]
        u, h = e["uncertainty"], e["uncertainty_heuristic"]
        kept_ratio = (u["kept_rmse"] or float("nan")) / e["rmse"]
        row = dict(set=s, input=name, images=e["images"], rmse=e["rmse"], network=u, heuristic=h,
                   ause_ratio=u["ause_rmse"] / h["ause_rmse"], kept_rmse_ratio=kept_ratio)
        rows.append(row)
        print(f"| {s} ({e['images']} frames) | {name} | {u['cov90']:.3f} | {u['cov95']:.3f} | "
              f"{u['ause_rmse']:.3f} / {h['ause_rmse']:.3f} = {row['ause_ratio']:.2f}x | "
              f"{u['nll']:.3f} / {h['nll']:.3f} | {u['kept_share']:.2f} (max_std {u['max_std']:g} m) | "
              f"{kept_ratio:.2f} |")
json.dump(rows, open(f"{out}/uncertainty_check.json", "w"), indent=2)
EOF
