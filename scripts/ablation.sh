#!/usr/bin/env bash
# Ablations under one budget, one factor at a time. Every arm trains the `small` inductive
# network on fresh synthetic rooms with the shipped indoor recipe (mix input, prior-relative
# loss, bf16 where the CPU has it), 2 epochs x 500 steps, Adam 1e-3 then 3e-4, seed 1; the arms
# differ in one factor only:
#   resnet18       ResNet-18 encoder, random init (the shipped models' network), procedural textures
#   lite0-frozen   EfficientNet-Lite0 encoder with its ImageNet weights, frozen throughout
#   lite0-ft       lite0-frozen's first epoch, then the whole network fine-tuned for a second
#                  (RUN/epochs/NNN are numbered from 0: epochs/000 is the end of the first)
#   lite0-scratch  EfficientNet-Lite0, random init (the architecture without ImageNet)
#   ENC+photo      arm ENC (resnet18 or lite0-frozen) on rooms whose surfaces wear photographs
#   ENC+mixed      arm ENC with photographs on half of the surfaces (synth textures=mixed)
# Each arm resumes where it stopped. Then every arm's last checkpoint is scored on the synthetic
# reproduction val (seed 2020, 96x128, 240 frames) and, when REAL_FRAMES is given, on its rooms
# (native size, --scale auto, planar line and 200 / 500 points) next to both classical fills.
# Prints a markdown table and writes RUNS/ablation.json.
#
#   bash scripts/ablation.sh RUNS [REAL_FRAMES] [ARMS...]
# (DEPTHFUSE_BIN: another build of depthfuse, e.g. a copy that later builds do not replace)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:?usage: ablation.sh RUNS [REAL_FRAMES] [ARMS...]}
real=${2:-}
shift $(( $# >= 2 ? 2 : $# ))
arms=("$@")
[ ${#arms[@]} -gt 0 ] || arms=(resnet18 lite0-frozen lite0-ft lite0-scratch)
bin=${DEPTHFUSE_BIN:-./target/release/depthfuse}
[ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
weights=.venv/pretrained/efficientnet-lite0.safetensors
mkdir -p "$runs"
cfg="$runs/ablation.toml"
cat > "$cfg" <<'EOF'
loss = "prior-relative"
keep_epochs = true
val_limit = 240
[optimizer]
lr_step_epochs = 1
EOF

train() {  # ARM TEXTURES EPOCHS FLAGS...
  local arm=$1 textures=$2 epochs=$3; shift 3
  local out="$runs/$arm"
  [ -f "$out/summary.json" ] && { echo "$arm: done"; return; }
  local resume=(); [ -d "$out/last" ] && resume=(--resume)
  echo "$arm: training ($(date -u +%H:%M))"
  "$bin" train --data "synth:indoor,seed=1,frames=4000,val=240,textures=$textures" --preset small \
    --sparsifier mix --seed 1 --config "$cfg" --epochs "$epochs" "$@" "${resume[@]}" --out "$out"
}

encoder_flags() {  # ENC
  case $1 in
    resnet18) ;;
    lite0-frozen) echo --encoder efficientnet-lite0 --pretrained "$weights" --freeze-encoder ;;
    *) echo "no texture arms on top of $1" >&2; exit 1 ;;
  esac
}

for arm in "${arms[@]}"; do
  case $arm in
    resnet18) train resnet18 procedural 2 ;;
    lite0-frozen) train lite0-frozen procedural 2 $(encoder_flags lite0-frozen) ;;
    lite0-ft)
      train lite0-frozen procedural 2 $(encoder_flags lite0-frozen)
      train lite0-ft procedural 1 --init "$runs/lite0-frozen/epochs/000" --lr 3e-4 ;;
    lite0-scratch) train lite0-scratch procedural 2 --encoder efficientnet-lite0 ;;
    *+photo|*+mixed) train "$arm" "${arm#*+}" 2 $(encoder_flags "${arm%+*}") ;;
    *) echo "unknown arm $arm" >&2; exit 1 ;;
  esac
done

# The reproduction's val frames (the shipped indoor model's synthetic table): other scenes.
rep=$runs/reproduction_data
[ -f "$rep/manifest.json" ] || "$bin" synth --kind indoor --count 1200 --seed 2020 --size 96x128 \
  --out "$rep" >/dev/null 2>&1
inputs=dataset,uniform:200,uniform:500
for arm in "${arms[@]}"; do
  [ -f "$runs/eval/$arm/synth/metrics.json" ] || "$bin" eval --checkpoint "$runs/$arm/last" \
    --data "$rep" --sparsifier $inputs --out "$runs/eval/$arm/synth" >/dev/null
  if [ -n "$real" ] && [ ! -f "$runs/eval/$arm/real/metrics.json" ]; then
    "$bin" eval --checkpoint "$runs/$arm/last" --data "$real/rooms" --sparsifier $inputs \
      --scale auto --out "$runs/eval/$arm/real" >/dev/null
  fi
done
if [ -n "$real" ]; then
  for baseline in nearest ipbasic; do
    [ -f "$runs/eval/$baseline/real/metrics.json" ] || "$bin" eval --model "$baseline" \
      --data "$real/rooms" --sparsifier $inputs --out "$runs/eval/$baseline/real" >/dev/null
  done
fi
python3 - "$runs" "$real" "${arms[@]}" <<'EOF'
import json, os, sys
runs, real, arms = sys.argv[1], sys.argv[2], sys.argv[3:]
inputs = ["planar line", "uniform:200", "uniform:500"]
def sweep(path):
    return [r["rmse"] for r in json.load(open(path))["sweep"]]
best = None
if real:
    fills = [sweep(f"{runs}/eval/{b}/real/metrics.json") for b in ("nearest", "ipbasic")]
    best = [min(a, b) for a, b in zip(*fills)]
head = "| arm | synthetic val: planar / 200 / 500 (m) |"
if real:
    head += " real rooms: planar / 200 / 500 (m) | real / best classical fill |"
print(head)
print("|---|---|" + ("---|---|" if real else ""))
rows = []
for arm in arms:
    s = sweep(f"{runs}/eval/{arm}/synth/metrics.json")
    row = {"arm": arm, "synthetic": dict(zip(inputs, s))}
    line = f"| {arm} | {' / '.join(f'{v:.3f}' for v in s)} |"
    if real:
        r = sweep(f"{runs}/eval/{arm}/real/metrics.json")
        ratio = [a / b for a, b in zip(r, best)]
        row["real_rooms"] = dict(zip(inputs, r))
        row["ratio_to_best_classical"] = dict(zip(inputs, ratio))
        line += f" {' / '.join(f'{v:.3f}' for v in r)} | {' / '.join(f'{v:.2f}x' for v in ratio)} |"
    print(line)
    rows.append(row)
if real:
    print(f"| best classical fill | | {' / '.join(f'{v:.3f}' for v in best)} | 1.00x |")
json.dump(rows, open(os.path.join(runs, "ablation.json"), "w"), indent=2)
EOF
