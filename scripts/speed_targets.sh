#!/usr/bin/env bash
# The speed and memory targets of a one-frame `complete` and of batch `complete`, measured the
# way docs/speed.md ("Where it stands") reports them: renders 72 synthetic 640x480 rooms (seed
# 41; the 52 of the train split are the batch), then prints each measurement as a markdown
# table. Run it on an otherwise idle machine, after `make build`.
#
#   bash scripts/speed_targets.sh [OUT] [RUNS] [MODELS]
#
# OUT (default out/speed_targets) holds the frames and the outputs; RUNS (default 3) is how
# many times each row runs, alternating the models; MODELS (default "indoor indoor-resnet") is
# the shipped models to time, in quotes. `outdoor` runs on 52 synthetic 375x1242 streets (seed
# 41) instead of the rooms.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/speed_targets}
runs=${2:-3}
models=${3:-indoor indoor-resnet}
bin=./target/release/depthfuse
[ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
command -v /usr/bin/time >/dev/null || { echo "needs /usr/bin/time (Debian: apt-get install time)" >&2; exit 1; }
rooms=$out/rooms
[ -f "$rooms/manifest.json" ] || "$bin" synth --kind indoor --count 72 --size 480x640 --seed 41 \
  --out "$rooms" >/dev/null 2>&1
streets=$out/streets
case " $models " in
  *" outdoor "*) [ -f "$streets/manifest.json" ] || "$bin" synth --kind outdoor --count 72 \
    --size 375x1242 --seed 41 --out "$streets" >/dev/null 2>&1 ;;
esac
frames_of() { if [ "$1" = outdoor ]; then echo "$streets"; else echo "$rooms"; fi; }
what_of() { if [ "$1" = outdoor ]; then echo "streets at 1242x375"; else echo "rooms at 640x480"; fi; }
rgb=$(ls "$rooms"/val/image/*.png | head -1)
sparse=$rooms/val/velodyne_raw/$(basename "$rgb")
echo "machine: $(lscpu | sed -n 's/^Model name: *//p' | head -1), $(nproc) cores, $(grep -o -w 'avx512_bf16\|amx_bf16' /proc/cpuinfo | sort -u | tr '\n' ' ')load $(cut -d' ' -f1 /proc/loadavg)"
# "0.28 s 260208 KB" -> "0.28 s, 254 MiB"
timed() { /usr/bin/time -f "%e %M" "$@" 2>&1 >/dev/null | tail -1 | awk '{printf "%.2f s, %.0f MiB", $1, $2 / 1024}'; }
echo
echo "| measurement | model | precision | run | result |"
echo "|---|---|---|---|---|"
for i in $(seq "$runs"); do
  echo "| \`depthfuse --help\`, start to exit | | | $i | $(timed "$bin" --help) |"
done
for i in $(seq "$runs"); do
  for model in $models; do
    [ "$model" = outdoor ] && continue
    echo "| one \`complete\` of a 640x480 room, start to exit | $model | auto | $i | $(timed "$bin" complete --rgb "$rgb" --sparse "$sparse" --checkpoint "$model" --out "$out/one_$model.png") |"
  done
done
for i in $(seq "$runs"); do
  for model in $models; do
    for precision in auto fp32 bf16; do
      rm -rf "$out/batch"
      line=$("$bin" complete --input "$(frames_of "$model")" --split train --sparsifier dataset --checkpoint "$model" \
        --precision "$precision" --out "$out/batch" 2>&1 | tail -1)
      # "inductive: 52 frames completed in 1.1 s (48.4 frames/s) -> DIR"
      fps=$(sed -n 's/.*completed in .* (\([0-9.]*\) frames\/s).*/\1/p' <<<"$line")
      [ -n "$fps" ] || { echo "batch complete failed: $line" >&2; exit 1; }
      n=$(ls "$(frames_of "$model")"/train/image | wc -l)
      echo "| batch \`complete\`, $n $(what_of "$model") | $model | $precision | $i | $fps frames/s, $(awk -v f="$fps" 'BEGIN { printf "%.1f", 1000 / f }') ms a frame |"
    done
  done
done
