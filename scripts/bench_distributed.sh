#!/usr/bin/env bash
# Steps per second of `depthfuse train` on 1 process vs 2 Gloo ranks on this machine, the same
# global batch (4) and frames: docs/distributed.md. Usage: scripts/bench_distributed.sh [BIN]
set -euo pipefail
BIN=${1:-target/release/depthfuse}
BIN=$(realpath "$BIN")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
"$BIN" synth --kind indoor --count 72 --seed 3 --size 96x128 --out data >/dev/null
common=(--data data --preset tiny --epochs 2 --optimizer adam --lr 0.002 --train-limit 64 --val-limit 4 --precision fp32)
echo "| network | processes x batch | steps | seconds | steps/s |"
echo "|---|---|---|---|---|"
for net in inductive depth; do
    extra=(); [ "$net" = depth ] && extra=(--stage depth)
    for setup in "1 4" "2 2"; do
        set -- $setup
        out="run-$net-$1"
        if [ "$1" = 1 ]; then
            "$BIN" train "${common[@]}" "${extra[@]}" --batch "$2" --out "$out" >/dev/null 2>&1
        else
            "$BIN" train "${common[@]}" "${extra[@]}" --batch "$2" --nproc "$1" --out "$out" >/dev/null 2>&1
        fi
        python3 -c "
import json; s = json.load(open('$out/summary.json'))
print(f\"| $net | $1 x $2 | {s['steps']} | {s['seconds']:.1f} | {s['steps'] / s['seconds']:.2f} |\")"
    done
done
