#!/usr/bin/env bash
# The encoder ablation: one budget, one factor. The `small` inductive network on fresh synthetic
# rooms (the shipped indoor recipe: mix input, prior-relative loss, bf16 where the CPU has it),
# 2 epochs x 500 steps, Adam 1e-3 then 3e-4, seed 1, with the context encoder
#   resnet18     ResNet-18, random init (the shipped models' encoder)
#   lite0-frozen EfficientNet-Lite0, ImageNet weights, frozen throughout
#   lite0-ft     EfficientNet-Lite0, ImageNet weights: lite0-frozen's first epoch, then the whole
#                network fine-tuned for the second at 3e-4 (the same schedule as the others)
#   lite0-scratch EfficientNet-Lite0, random init (the architecture without ImageNet)
# Each arm resumes where it stopped. Then every arm's last checkpoint is scored on the synthetic
# reproduction val (seed 2020, 96x128, 240 frames) and, when REAL_FRAMES is given, on its rooms (native size,
# --scale auto, planar line and 200 / 500 points) next to both classical fills.
#
#   bash scripts/encoder_ablation.sh RUNS [REAL_FRAMES] [ARMS...]
# (DEPTHFUSE_BIN: another build of depthfuse, e.g. a copy that later builds do not replace)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:?usage: encoder_ablation.sh RUNS [REAL_FRAMES] [ARMS...]}
real=${2:-}
shift $(( $# >= 2 ? 2 : $# ))
arms=("$@")
[ ${#arms[@]} -gt 0 ] || arms=(resnet18 lite0-frozen lite0-ft lite0-scratch)
bin=${DEPTHFUSE_BIN:-./target/release/depthfuse}
[ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
weights=.venv/pretrained/efficientnet-lite0.safetensors
data="synth:indoor,seed=1,frames=4000,val=240"
mkdir -p "$runs"
cfg="$runs/ablation.toml"
cat > "$cfg" <<'EOF'
loss = "prior-relative"
keep_epochs = true
val_limit = 240
[optimizer]
lr_step_epochs = 1
EOF
common=(--data "$data" --preset small --sparsifier mix --seed 1 --config "$cfg")

train() {  # ARM EPOCHS FLAGS...
  local arm=$1 epochs=$2; shift 2
  local out="$runs/$arm"
  [ -f "$out/summary.json" ] && { echo "$arm: done"; return; }
  local resume=(); [ -d "$out/last" ] && resume=(--resume)
  echo "$arm: training ($(date -u +%H:%M))"
  "$bin" train "${common[@]}" --epochs "$epochs" "$@" "${resume[@]}" --out "$out"
}

for arm in "${arms[@]}"; do
  case $arm in
    resnet18) train resnet18 2 ;;
    lite0-frozen) train lite0-frozen 2 --encoder efficientnet-lite0 --pretrained "$weights" --freeze-encoder ;;
    lite0-ft)
      train lite0-frozen 2 --encoder efficientnet-lite0 --pretrained "$weights" --freeze-encoder
      train lite0-ft 1 --init "$runs/lite0-frozen/epochs/001" --lr 3e-4 ;;
    lite0-scratch) train lite0-scratch 2 --encoder efficientnet-lite0 ;;
    *) echo "unknown arm $arm" >&2; exit 1 ;;
  esac
done

# The reproduction's val frames (the shipped indoor model's synthetic table): other scenes.
rep=$runs/reproduction_data
[ -f "$rep/manifest.json" ] || "$bin" synth --kind indoor --count 1200 --seed 2020 --size 96x128 \
  --out "$rep" >/dev/null 2>&1
for arm in "${arms[@]}"; do
  "$bin" eval --checkpoint "$runs/$arm/last" --data "$rep" --sparsifier dataset,uniform:200,uniform:500 \
    --out "$runs/eval/$arm/synth" >/dev/null
  if [ -n "$real" ]; then
    "$bin" eval --checkpoint "$runs/$arm/last" --data "$real/rooms" --sparsifier dataset,uniform:200,uniform:500 \
      --scale auto --out "$runs/eval/$arm/real" >/dev/null
  fi
done
if [ -n "$real" ]; then
  for baseline in nearest ipbasic; do
    "$bin" eval --model "$baseline" --data "$real/rooms" --sparsifier dataset,uniform:200,uniform:500 \
      --out "$runs/eval/$baseline/real" >/dev/null
  done
fi
python3 - "$runs" "$real" "${arms[@]}" <<'EOF'
import json, os, sys
runs, real, arms = sys.argv[1], sys.argv[2], sys.argv[3:]
inputs = ["planar line", "uniform:200", "uniform:500"]
def sweep(path):
    return [r["rmse"] for r in json.load(open(path))["sweep"]]
rows = []
best = None
if real:
    fills = [sweep(f"{runs}/eval/{b}/real/metrics.json") for b in ("nearest", "ipbasic")]
    best = [min(a, b) for a, b in zip(*fills)]
head = "| encoder | synthetic val: planar / 200 / 500 (m) |"
if real:
    head += " real rooms: planar / 200 / 500 (m) | real / best classical fill |"
print(head)
print("|---|---|" + ("---|---|" if real else ""))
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
json.dump(rows, open(os.path.join(runs, "encoder_ablation.json"), "w"), indent=2)
EOF
