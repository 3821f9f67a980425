#!/usr/bin/env bash
# Should CANDIDATE replace a shipped model? It and the shipped model (or BASE) on every check of
# the replace rule, side by side: the reproduction's val split (its synth command; planar and
# 50 / 200 / 500 uniform points), held-out synthetic seed 31 at three sizes
# (scripts/synthetic_sizes.sh) and the real dev frames of that kind (scripts/real_check.sh).
# Prints a markdown table of mean RMSE (m) and a verdict: replace only when the candidate is
# better on every row. Writes OUT/compare.json.
#
#   bash scripts/compare_models.sh indoor|outdoor CANDIDATE BASE OUT REAL_FRAMES
#
# REAL_FRAMES (required) is a folder of real RGB-D frames with rooms/ and streets/ in
# depthfuse's folder format (scripts/real_check.sh; docs/data.md, "Real frames"). BASE and OUT
# may be given as '' for their defaults: the shipped model of that kind and out/compare/KIND.
# Relative paths are from the repository root. Both models run in one precision (eval's auto),
# so compare within a run.
# With REUSE_BASE=1, BASE's scores are taken from OUT/base when a finished run of the same BASE
# left them there (OUT/base/done), so several candidates can be checked against one base run.
set -euo pipefail
usage="usage: bash scripts/compare_models.sh indoor|outdoor CANDIDATE BASE OUT REAL_FRAMES
  BASE and OUT may be '' (the shipped model of that kind; out/compare/KIND); REAL_FRAMES: a
  folder of real RGB-D frames with rooms/ and streets/ (docs/data.md, \"Real frames\")"
[ $# -ge 5 ] && [ -n "$5" ] || { echo "$usage" >&2; exit 2; }
cd "$(dirname "$0")/.."
kind=${1:?indoor or outdoor}
cand=${2:?a candidate model: run or checkpoint folder}
base=${3:-$kind}
out=${4:-out/compare/$kind}
real=$5
bin=./target/release/depthfuse
[ -x "$bin" ] || { echo "build first: make build" >&2; exit 1; }
case $kind in
  indoor) seed=2020; size=96x128; real_kind=rooms ;;
  outdoor) seed=2021; size=80x256; real_kind=streets ;;
  *) echo "kind: indoor or outdoor" >&2; exit 1 ;;
esac
rep=$out/reproduction_data
[ -f "$rep/manifest.json" ] || "$bin" synth --kind "$kind" --count 1200 --seed "$seed" \
  --size "$size" --out "$rep" >/dev/null 2>&1
for who in base candidate; do
  model=$base; [ "$who" = candidate ] && model=$cand
  if [ "$who" = base ] && [ "${REUSE_BASE:-0}" = 1 ] && [ "$(cat "$out/base/done" 2>/dev/null)" = "$base" ]; then
    echo "reusing $out/base (BASE $base)" >&2
    continue
  fi
  rm -f "$out/$who/done"
  "$bin" eval --checkpoint "$model" --data "$rep" \
    --sparsifier dataset,uniform:50,uniform:200,uniform:500 --out "$out/$who/reproduction" >/dev/null
  bash scripts/synthetic_sizes.sh "$kind" "$model" "$out/$who/sizes" >/dev/null
  if [ "$kind" = indoor ]; then
    bash scripts/real_check.sh "$real" "$out/$who/real" "$model" outdoor >/dev/null
  else
    bash scripts/real_check.sh "$real" "$out/$who/real" indoor "$model" >/dev/null
  fi
  echo "$model" > "$out/$who/done"
done
python3 - "$out" "$kind" "$real_kind" "$base" "$cand" <<'PY'
import json, sys
out, kind, real_kind, base, cand = sys.argv[1:]
def rows(who):
    r = []
    rep = json.load(open(f"{out}/{who}/reproduction/metrics.json"))["sweep"]
    for name, s in zip(["planar", "uniform:50", "uniform:200", "uniform:500"], rep):
        r.append((f"reproduction val ({s['images']} frames)", name, s["rmse"]))
    for s in json.load(open(f"{out}/{who}/sizes/synthetic_sizes.json")):
        r.append((f"held-out seed 31, {s['size']}", s["input"], s["rmse"]["model"]))
    for s in json.load(open(f"{out}/{who}/real/real_check.json")):
        if s["kind"] == real_kind:
            r.append((f"real {real_kind} ({s['frames']} frames)", s["input"], s["rmse"]["model"]))
    return r
b, c = rows("base"), rows("candidate")
assert [x[:2] for x in b] == [x[:2] for x in c], "the two runs scored different rows"
print(f"| data | input | `{base}` | `{cand}` | candidate better? |")
print("|---|---|---|---|---|")
table, wins = [], 0
for (data, inp, rb), (_, _, rc) in zip(b, c):
    better = rc < rb
    wins += better
    print(f"| {data} | {inp} | {rb:.4f} | {rc:.4f} | {'yes' if better else '**no**'} ({(rc - rb) / rb:+.1%}) |")
    table.append({"data": data, "input": inp, "base": rb, "candidate": rc, "better": better})
replace = wins == len(table)
print(f"\nbetter on {wins} of {len(table)} rows: {'replace' if replace else 'keep'} `{base}`"
      f"{'' if replace else ' (the rule: better on every row)'}")
json.dump({"kind": kind, "base": base, "candidate": cand, "rows": table, "replace": replace},
          open(f"{out}/compare.json", "w"), indent=2)
PY
