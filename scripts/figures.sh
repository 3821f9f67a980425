#!/usr/bin/env bash
# Reruns every command behind the README's tables and pictures with the shipped models, and
# rewrites those tables in place (README.md, and the same tables in docs/results.md) between
# their markers, `<!-- figures:NAME -->` ... `<!-- /figures:NAME -->`; under each table it
# states the commands, the models and the machine (scripts/figures.py renders them).
#
#   bash scripts/figures.sh [--dry-run] [--render-only] [--only PARTS] REAL_FRAMES [OUT]
#   make figures REAL_FRAMES=DIR
#
# REAL_FRAMES (required): a folder of real RGB-D frames with rooms/ and streets/ in depthfuse's
# folder format (docs/data.md, "Real frames", says where such frames come from); every frame in
# it is scored. OUT (default out/figures) keeps every output; the synthetic data in it is reused
# by a later run. Relative paths are from the repository root, where the script runs.
#
# PARTS (comma-separated; default all of them):
#   synthetic    the README's synthetic results rows: the reproduction's val splits (seeds 2020
#                and 2021), the shipped models and both classical fills, fp32 (a few minutes)
#   real-frames  the real-frame rows: scripts/real_check.sh over REAL_FRAMES, fp32 (minutes)
#   speed        the speed table: `depthfuse bench complete --precision fp32` and the bench
#                commands of the forward and training rows (tens of minutes; the timings are
#                only as good as the machine is quiet)
#   demo         `depthfuse demo` into OUT/demo: its examples.png becomes docs/img/demo_examples.png
#                and its scores the demo table of docs/results.md (a few minutes)
#
# --dry-run prints the commands and runs nothing; --render-only runs nothing but rewrites the
# tables from what an earlier run left in OUT.
set -euo pipefail
usage="usage: bash scripts/figures.sh [--dry-run] [--render-only] [--only PARTS] REAL_FRAMES [OUT]
  PARTS: synthetic,real-frames,speed,demo (the default: all)
  REAL_FRAMES: a folder of real RGB-D frames with rooms/ and streets/ in depthfuse's folder
  format (docs/data.md, \"Real frames\")"
dry=0
render_only=0
parts=synthetic,real-frames,speed,demo
while [ $# -gt 0 ]; do
  case $1 in
    --dry-run) dry=1; shift ;;
    --render-only) render_only=1; shift ;;
    --only) [ $# -ge 2 ] || { echo "$usage" >&2; exit 2; }; parts=$2; shift 2 ;;
    --only=*) parts=${1#--only=}; shift ;;
    -h|--help) echo "$usage"; exit 0 ;;
    --) shift; break ;;
    -*) echo "unknown option $1" >&2; echo "$usage" >&2; exit 2 ;;
    *) break ;;
  esac
done
[ $# -ge 1 ] && [ $# -le 2 ] && [ -n "$1" ] || { echo "$usage" >&2; exit 2; }
cd "$(dirname "$0")/.."
real=$1
out=${2:-out/figures}
for part in ${parts//,/ }; do
  case $part in
    synthetic|real-frames|speed|demo) ;;
    *) echo "unknown part $part" >&2; echo "$usage" >&2; exit 2 ;;
  esac
done
bin=./target/release/depthfuse
if [ "$dry" = 0 ] && [ "$render_only" = 0 ]; then
  [ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
  for kind in rooms streets; do
    [ -d "$real/$kind" ] || { echo "$real/$kind: missing (REAL_FRAMES needs rooms/ and streets/; docs/data.md, \"Real frames\")" >&2; exit 1; }
  done
fi

# A command as a shell line: plain words as they are, the others quoted.
show() {
  local a line=+
  for a in "$@"; do
    if [[ $a =~ ^[A-Za-z0-9_./:=,@%+-]+$ ]]; then line+=" $a"; else line+=" $(printf '%q' "$a")"; fi
  done
  printf '%s' "$line"
}
# Prints a command and runs it unless --dry-run.
run() {
  printf '%s\n' "$(show "$@")" >&2
  [ "$dry" = 1 ] || "$@"
}
# The same, with stdout into a file.
run_to() {
  local file=$1; shift
  printf '%s > %s\n' "$(show "$@")" "$(show "$file" | cut -c3-)" >&2
  [ "$dry" = 1 ] || "$@" > "$file"
}
# The machine a part ran on, kept beside its outputs for the tables' notes.
machine() {
  run mkdir -p "$out/$1"
  run_to "$out/$1/machine.json" python3 scripts/figures.py machine
}

synthetic() {
  machine synthetic
  local kind seed size data
  for kind in indoor outdoor; do
    case $kind in
      indoor) seed=2020; size=96x128 ;;
      outdoor) seed=2021; size=80x256 ;;
    esac
    data=$out/synthetic/$kind/data
    # The data of `depthfuse reproduce --kind KIND`; kept for a later run.
    if [ "$dry" = 1 ] || [ ! -f "$data/manifest.json" ]; then
      run "$bin" synth --kind "$kind" --count 1200 --seed "$seed" --size "$size" --out "$data"
    fi
    run "$bin" eval --checkpoint "$kind" --data "$data" --sparsifier dataset,uniform:50,uniform:200,uniform:500 \
      --precision fp32 --out "$out/synthetic/$kind/model"
    for baseline in nearest ipbasic; do
      run "$bin" eval --model "$baseline" --data "$data" --sparsifier dataset,uniform:50,uniform:200,uniform:500 \
        --out "$out/synthetic/$kind/$baseline"
    done
  done
}

# The other shipped models on the real frames, beside the defaults: one "ROOMS STREETS" pair
# each ('-': none).
more_real_models=("indoor-resnet -" "indoor-40k -")

real_frames() {
  machine real_check
  run env PRECISION=fp32 bash scripts/real_check.sh "$real" "$out/real_check"
  local i pair
  run rm -rf "$out"/real_check_more_*
  for i in "${!more_real_models[@]}"; do
    read -r -a pair <<<"${more_real_models[$i]}"
    run env PRECISION=fp32 bash scripts/real_check.sh "$real" "$out/real_check_more_$((i + 1))" "${pair[@]}"
  done
  for kind in rooms streets; do
    run cp "$real/$kind/manifest.json" "$out/real_check/$kind.manifest.json"
  done
}

speed() {
  machine speed
  local load
  load=$(cut -d' ' -f1 /proc/loadavg 2>/dev/null || echo 0)
  if awk -v l="$load" 'BEGIN { exit !(l > 1.0) }'; then
    echo "warning: load average $load: other work on this machine slows the timings" >&2
  fi
  run_to "$out/speed/complete.md" "$bin" bench complete --precision fp32
  run_to "$out/speed/model_small.md" "$bin" bench model --variant inductive --preset small --size 228x304
  run_to "$out/speed/model_paper.md" "$bin" bench model --variant inductive --preset paper
  run_to "$out/speed/train_small.md" "$bin" bench train --variant inductive --preset small
  run_to "$out/speed/ros.md" "$bin" bench ros --precision auto
}

demo() {
  machine demo
  run rm -rf "$out/demo/run"
  run "$bin" demo --out "$out/demo/run"
  for f in summary.json summary_uniform200.json; do
    run cp "$out/demo/run/$f" "$out/demo/$f"
  done
  run cp "$out/demo/run/examples.png" docs/img/demo_examples.png
}

if [ "$render_only" = 0 ]; then
  for part in ${parts//,/ }; do
    echo "== $part" >&2
    case $part in
      synthetic) synthetic ;;
      real-frames) real_frames ;;
      speed) speed ;;
      demo) demo ;;
    esac
  done
fi
run python3 scripts/figures.py render "$out" . "$parts"
