#!/usr/bin/env bash
# The scene and input factors of the rooms recipe, one at a time under one budget. Every arm
# trains `indoor`'s recipe (the `small` inductive network, EfficientNet-Lite0 with its ImageNet
# weights frozen, photographs on half of the surfaces, mix input, prior-relative loss, the
# uncertainty head beside; models/indoor/recipe.toml) for 3 epochs x 1,000 steps, Adam 1e-3,
# batch 8, seed 23, bf16; the arms differ from `base` in one factor only:
#   base      none (the same frames and steps as `indoor`'s own run up to 3,000 steps)
#   light     lighting=varied: 1-3 tinted lamps, a wider ambient range
#   holes     holes=0.5: a structured-light camera's holes in half of the frames' ground truth
#   res       size=192x256: the network trains (and so runs) at twice the resolution
#   small     room=2.5..5: smaller main rooms (preset 3..7.5 m a side)
#   clutter   furniture=15..40: more furniture and clutter tried (preset 5..24)
#   mount     height=0.3..2.2,pitch=-20..40: a wider camera mount (preset 0.6..1.8 m, -10..25 deg)
#   dense     --sparsifier mix:100-1000: more uniform points in training (preset mix, 50-500)
# Each arm resumes where it stopped. Its last checkpoint is then scored on the reproduction val
# (240 frames of seed 2020 at 96x128, other scenes, preset factors), on 24 held-out rooms at
# 480x640 (seed 31, scale-aware inference as for a camera's frames) and, when REAL_FRAMES is
# given, on its rooms (planar line, 200 and 500 uniform points). Prints a markdown table and
# writes RUNS/factor_ablation.json.
#
#   bash scripts/factor_ablation.sh RUNS [REAL_FRAMES] [ARMS...]
# (DEPTHFUSE_BIN: another build of depthfuse, e.g. a copy that later builds do not replace)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:?usage: factor_ablation.sh RUNS [REAL_FRAMES] [ARMS...]}
real=${2:-}
shift $(( $# >= 2 ? 2 : $# ))
arms=("$@")
[ ${#arms[@]} -gt 0 ] || arms=(base light holes res small clutter mount dense)
bin=${DEPTHFUSE_BIN:-./target/release/depthfuse}
[ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
mkdir -p "$runs"

train() {  # ARM FACTOR SPARSIFIER
  local arm=$1 factor=$2 sparsifier=$3
  local out="$runs/$arm"
  [ -f "$out/summary.json" ] && { echo "$arm: done"; return; }
  local resume=(); [ -d "$out/last" ] && resume=(--resume)
  echo "$arm: training ($(date -u +%H:%M))"
  "$bin" train --encoder efficientnet-lite0 --pretrained .venv/pretrained/efficientnet-lite0.safetensors \
    --freeze-encoder --data "synth:indoor,seed=23,textures=mixed$factor" --sparsifier "$sparsifier" \
    --preset small --epochs 3 --seed 23 --lr 1e-3 --precision bf16 \
    --config models/indoor/recipe.toml "${resume[@]}" --out "$out"
}

for arm in "${arms[@]}"; do
  case $arm in
    base) train base "" mix ;;
    light) train light ",lighting=varied" mix ;;
    holes) train holes ",holes=0.5" mix ;;
    res) train res ",size=192x256" mix ;;
    small) train small ",room=2.5..5" mix ;;
    clutter) train clutter ",furniture=15..40" mix ;;
    mount) train mount ",height=0.3..2.2,pitch=-20..40" mix ;;
    dense) train dense "" mix:100-1000 ;;
    *) echo "unknown arm $arm" >&2; exit 1 ;;
  esac
done

rep=$runs/reproduction_data
[ -f "$rep/manifest.json" ] || "$bin" synth --kind indoor --count 1200 --seed 2020 --size 96x128 \
  --out "$rep" >/dev/null 2>&1
held=$runs/held_out_480x640
[ -f "$held/manifest.json" ] || "$bin" synth --kind indoor --count 24 --seed 31 --size 480x640 \
  --val-fraction 1 --out "$held" >/dev/null 2>&1
inputs=dataset,uniform:200,uniform:500
sets=("rep:$rep" "held:$held")
[ -n "$real" ] && sets+=("real:$real/rooms")
for arm in "${arms[@]}"; do
  for set in "${sets[@]}"; do
    name=${set%%:*} data=${set#*:}
    [ -f "$runs/eval/$arm/$name/metrics.json" ] || "$bin" eval --checkpoint "$runs/$arm/last" \
      --data "$data" --sparsifier $inputs --out "$runs/eval/$arm/$name" >/dev/null
  done
done
python3 - "$runs" "$real" "${arms[@]}" <<'EOF'
import json, os, sys
runs, real, arms = sys.argv[1], sys.argv[2], sys.argv[3:]
inputs = ["planar line", "uniform:200", "uniform:500"]
sets = [("rep", "reproduction val"), ("held", "held-out 480x640")] + ([("real", "real rooms")] if real else [])
def sweep(arm, name):
    return [r["rmse"] for r in json.load(open(f"{runs}/eval/{arm}/{name}/metrics.json"))["sweep"]]
print("| arm | " + " | ".join(f"{title}: planar / 200 / 500 (m)" for _, title in sets) + " |")
print("|---|" + "---|" * len(sets))
rows = []
for arm in arms:
    scores = {name: sweep(arm, name) for name, _ in sets}
    print(f"| {arm} | " + " | ".join(" / ".join(f"{v:.3f}" for v in scores[n]) for n, _ in sets) + " |")
    rows.append({"arm": arm, **{n: dict(zip(inputs, s)) for n, s in scores.items()}})
json.dump(rows, open(os.path.join(runs, "factor_ablation.json"), "w"), indent=2)
EOF
