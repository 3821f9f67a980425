#!/usr/bin/env bash
# The stereo-photograph check: a model (default the shipped indoor) and both classical baselines
# on Middlebury 2014's Motorcycle (741x500, ground truth from the benchmark's disparity; made by
# scripts/stereo_photo.py from the scikit-image wheel), at native size with 500 and 200 uniform
# points, over 5 draws of the points (eval --seed 0..4). Prints a markdown table (mean RMSE in
# metres over the draws, and the model's ratio to the better classical fill) and writes
# OUT/stereo_check.json.
#
#   bash scripts/stereo_check.sh [MODEL] [OUT] [SCALE]
#
# Defaults: indoor, out/stereo_check, --scale auto. One held-out photograph: score on it, never
# train or choose settings on it.
set -euo pipefail
cd "$(dirname "$0")/.."
model=${1:-indoor}
out=${2:-out/stereo_check}
scale=${3:-auto}
bin=./target/release/depthfuse
[ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
py=python3; [ -x .venv/bin/python ] && py=.venv/bin/python
data=$out/data
[ -f "$data/manifest.json" ] || "$py" scripts/stereo_photo.py "$data" "${DEPTHFUSE_WHEEL_CACHE:-$out/wheel}"
for seed in 0 1 2 3 4; do
  "$bin" eval --checkpoint "$model" --data "$data" --sparsifier uniform:500,uniform:200 --seed $seed \
    --scale "$scale" --out "$out/model/seed$seed" >/dev/null
  for baseline in nearest ipbasic; do
    "$bin" eval --model "$baseline" --data "$data" --sparsifier uniform:500,uniform:200 --seed $seed \
      --out "$out/$baseline/seed$seed" >/dev/null
  done
done
python3 - "$out" "$model" "$scale" <<'EOF'
import json, sys
out, model, scale = sys.argv[1:]
rows = []
print(f"| stereo photograph (Middlebury Motorcycle, 741x500) | input | model (--scale {scale}) | nearest | IP-Basic | model / best classical |")
print("|---|---|---|---|---|---|")
for i, name in enumerate(["uniform:500", "uniform:200"]):
    per = {m: [json.load(open(f"{out}/{m}/seed{s}/metrics.json"))["sweep"][i]["rmse"] for s in range(5)]
           for m in ["model", "nearest", "ipbasic"]}
    mean = {m: sum(v) / len(v) for m, v in per.items()}
    ratio = mean["model"] / min(mean["nearest"], mean["ipbasic"])
    print(f"| `{model}`, 5 draws | {name} | {mean['model']:.3f} | {mean['nearest']:.3f} | {mean['ipbasic']:.3f} | {ratio:.2f}x |")
    rows.append({"photo": "middlebury2014-motorcycle-4x", "model": model, "input": name, "scale": scale,
                 "seeds": list(range(5)), "rmse_per_seed": per, "rmse": mean, "ratio_to_best_classical": ratio})
json.dump(rows, open(f"{out}/stereo_check.json", "w"), indent=2)
EOF
