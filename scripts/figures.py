#!/usr/bin/env python3
"""The tables of README.md and docs/results.md from the outputs of scripts/figures.sh.

    python3 scripts/figures.py machine                 # this machine, as JSON (figures.sh keeps it per part)
    python3 scripts/figures.py render OUT ROOT PARTS   # rewrite the marked tables under ROOT from OUT

PARTS is a comma-separated list of synthetic, real-frames, speed, demo. Each table sits in its
file between `<!-- figures:NAME -->` and `<!-- /figures:NAME -->`; everything between the two
markers is replaced, the rest of the file is left as it is. Under each table: the commands that
made it, the models, and the machine (lscpu's "Model name", the CPU count and whether the CPU
has the avx512_bf16 and AMX flags). Pure Python, no dependencies.
"""
import datetime
import glob
import json
import os
import re
import subprocess
import sys
import textwrap

# Where each part's tables go: (file under ROOT, block name).
TARGETS = {
    "synthetic": [("README.md", "synthetic")],
    "real-frames": [("README.md", "real-frames"), ("docs/results.md", "real-frames")],
    "speed": [("README.md", "speed")],
    "demo": [("docs/results.md", "demo")],
}

# The commands behind each part, as figures.sh runs them (REAL_FRAMES and OUT are its arguments).
SYNTH = {
    "indoor": ("rooms", 2020, "96x128"),
    "outdoor": ("streets", 2021, "80x256"),
}
SWEEP = "dataset,uniform:50,uniform:200,uniform:500"


def machine():
    """This machine: CPU model, count, bf16 flags, load and date."""
    text = ""
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    except OSError:
        pass
    model = re.search(r"^Model name:\s*(.+)$", text, re.M)
    flags = re.search(r"^Flags:\s*(.+)$", text, re.M)
    if model is None or flags is None:
        # No lscpu: the kernel's view.
        try:
            cpuinfo = open("/proc/cpuinfo").read()
        except OSError:
            cpuinfo = ""
        model = model or re.search(r"^model name\s*:\s*(.+)$", cpuinfo, re.M)
        flags = flags or re.search(r"^flags\s*:\s*(.+)$", cpuinfo, re.M)
    flag_set = set(flags.group(1).split()) if flags else set()
    return {
        "cpu": model.group(1).strip() if model else "unknown CPU",
        "cpus": os.cpu_count(),
        "avx512_bf16": "avx512_bf16" in flag_set,
        "amx": bool({"amx_bf16", "amx_tile"} & flag_set),
        "load_1min": round(os.getloadavg()[0], 2),
        "date": datetime.date.today().isoformat(),
    }


def describe(m):
    """One line for a table's note."""
    bf16 = "avx512_bf16" if m["avx512_bf16"] else "no avx512_bf16"
    amx = "AMX" if m["amx"] else "no AMX"
    return (f"{m['cpus']}-core {m['cpu']} (lscpu), {bf16}, {amx}; load average "
            f"{m['load_1min']:g} at the start; {m['date']}")


def auto_precision(m):
    """What `--precision auto` picks on that CPU (the binary's rule: bf16 with AVX512-BF16)."""
    return "bf16" if m["avx512_bf16"] else "fp32"


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError:
        sys.exit(f"{path}: missing (run the part first: bash scripts/figures.sh --only PART ...)")


def sweep_entry(metrics, sparsifier):
    for e in metrics["sweep"]:
        if e["sparsifier"] == sparsifier:
            return e
    sys.exit(f"no {sparsifier} in the sweep ({[e['sparsifier'] for e in metrics['sweep']]})")


def note(text):
    """The note under a table, wrapped as the pages are."""
    return "\n".join(textwrap.wrap(text, 96, break_long_words=False, break_on_hyphens=False))


def size_of(manifest):
    w, h = manifest.get("width"), manifest.get("height")
    return f"{w}x{h}" if w and h else "native sizes"


HEADER = ("| frames | input | shipped model | nearest | IP-Basic | model / best classical |\n"
          "|---|---|---|---|---|---|")


def row(label, name, m, n, b):
    label = f" {label} " if label else " "
    return f"|{label}| {name} | {m:.3f} | {n:.3f} | {b:.3f} | **{m / min(n, b):.2f}x** |"


def synthetic(out):
    lines = [HEADER]
    m = load(f"{out}/synthetic/machine.json")
    for kind, (what, seed, size) in SYNTH.items():
        base = f"{out}/synthetic/{kind}"
        scores = {w: load(f"{base}/{w}/metrics.json") for w in ["model", "nearest", "ipbasic"]}
        for i, (sparsifier, name) in enumerate([("dataset", "planar LIDAR"),
                                                ("uniform:200", "200 uniform points")]):
            e, n, b = (sweep_entry(scores[w], sparsifier) for w in ["model", "nearest", "ipbasic"])
            label = f"synthetic {what}, {e['images']} at {size}" if i == 0 else ""
            lines.append(row(label, name, e["rmse"], n["rmse"], b["rmse"]))
    text = (
        "Val splits of `depthfuse synth --kind indoor --count 1200 --seed 2020 --size 96x128 --out D` "
        "and `--kind outdoor --seed 2021 --size 80x256` (the data of `depthfuse reproduce`), scored "
        f"with `depthfuse eval --checkpoint indoor|outdoor --data D --sparsifier {SWEEP} "
        "--precision fp32` and `--model nearest|ipbasic`. Models: the shipped `indoor` (rooms) and "
        f"`outdoor` (streets), `--scale auto`. Machine: {describe(m)}. Made by `bash scripts/figures.sh`."
    )
    return "\n".join(lines) + "\n\n" + note(text)


REAL_HEADER = ("| frames | input | shipped model | model RMSE | nearest | IP-Basic | model / best classical |\n"
               "|---|---|---|---|---|---|---|")


def real_frames(out):
    """The default models' rows, and under each the other shipped models' on the same input."""
    rows = load(f"{out}/real_check/real_check.json")
    # real_check_more_1, _2, ...: the other shipped models, in figures.sh's order.
    for more in sorted(glob.glob(f"{out}/real_check_more_*/real_check.json"),
                       key=lambda p: int(p.split("real_check_more_")[1].split("/")[0])):
        rows += load(more)
    m = load(f"{out}/real_check/machine.json")
    lines = [REAL_HEADER]
    counts = {}
    names = {"planar line": "planar LIDAR", "uniform:200": "200 uniform points",
             "uniform:500": "500 uniform points"}
    inputs = list(dict.fromkeys(r["input"] for r in rows))
    cell = lambda text: f" {text} " if text else " "
    for kind in ["rooms", "streets"]:
        of_kind = [r for r in rows if r["kind"] == kind]
        if not of_kind:
            continue
        manifest = load(f"{out}/real_check/{kind}.manifest.json")
        counts[kind] = of_kind[0]["frames"]
        label = f"real {kind}, {counts[kind]} at {size_of(manifest)}"
        for inp in inputs:
            for i, r in enumerate(x for x in of_kind if x["input"] == inp):
                s = r["rmse"]
                name = names.get(inp, inp) if i == 0 else ""
                lines.append(f"|{cell(label)}|{cell(name)}| `{r['model']}` | {s['model']:.3f} | {s['nearest']:.3f} | "
                             f"{s['ipbasic']:.3f} | **{s['model'] / min(s['nearest'], s['ipbasic']):.2f}x** |")
                label = ""
    models = list(dict.fromkeys(f"`{r['model']}` ({r['kind']})" for r in rows))
    precision = rows[0].get("precision", "auto")
    if precision == "auto":
        precision = f"auto = {auto_precision(m)} here"
    total = sum(counts.values())
    text = (
        f"`PRECISION=fp32 bash scripts/real_check.sh REAL_FRAMES OUT [ROOMS_MODEL STREETS_MODEL]` over "
        f"every frame of `REAL_FRAMES/` ({counts.get('rooms', 0)} rooms, {counts.get('streets', 0)} "
        "streets; `eval` of the model at `--scale auto` and of nearest fill and IP-Basic, at the "
        f"frames' planar LIDAR line and 200 and 500 uniform points). Models: {', '.join(models)}, "
        f"precision {precision}. Machine: {describe(m)}. Made by `bash scripts/figures.sh`. "
        f"{total} real frames are enough to see a method fail, not to rank close ones."
    )
    return "\n".join(lines) + "\n\n" + note(text)


def bench_tables(path):
    """The markdown tables `depthfuse bench` prints: a list of (heading, [row dicts])."""
    try:
        text = open(path).read()
    except FileNotFoundError:
        sys.exit(f"{path}: missing (run the part first: bash scripts/figures.sh --only speed ...)")
    tables, heading, header = [], None, None
    for line in text.splitlines():
        if line.startswith("## "):
            heading, header = line[3:], None
        elif line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if header is None:
                header = cells
                tables.append((heading, []))
            elif not all(set(c) <= set("-:") for c in cells):
                tables[-1][1].append(dict(zip(header, cells)))
    return tables


def find(tables, heading_start, **keys):
    for heading, rows in tables:
        if heading and heading.startswith(heading_start):
            for r in rows:
                if all(r.get(k) == v for k, v in keys.items()):
                    return r
    sys.exit(f"bench output: no row {keys} under '{heading_start}...'")


def speed(out):
    m = load(f"{out}/speed/machine.json")
    complete = bench_tables(f"{out}/speed/complete.md")
    small = bench_tables(f"{out}/speed/model_small.md")
    paper = bench_tables(f"{out}/speed/model_paper.md")
    train = bench_tables(f"{out}/speed/train_small.md")
    ros = bench_tables(f"{out}/speed/ros.md")
    room = find(complete, "complete one frame", model="indoor", stage="PNGs in, PNG out")
    street = find(complete, "complete one frame", model="outdoor", stage="PNGs in, PNG out")
    bag = find(complete, "ROS 2 bag")
    fs = find(small, "forward", variant="inductive", preset="Small", size="228x304")
    fp = find(paper, "forward", variant="inductive", preset="Paper", size="228x304")
    ts = find(train, "training step", variant="inductive", preset="Small")
    live = find(ros, "ROS 2 node live")
    cb = "`depthfuse bench complete --precision fp32`"
    lines = [
        "| what | command | model | time |",
        "|---|---|---|---|",
        f"| a 640x480 room, PNGs in, PNG out | {cb} | `indoor` | {room['fp32 ms']} ms |",
        f"| a 1242x375 street, PNGs in, PNG out | {cb} | `outdoor` | {street['fp32 ms']} ms |",
        f"| a 640x480 ROS 2 bag into a bag, with uncertainty | {cb} | `indoor` | {bag['fp32 frames/s']} frames/s |",
        f"| the live ROS 2 node, 640x480 at 30 Hz + LIDAR at 15 Hz, {live['precision']} | `depthfuse bench ros --precision auto` "
        f"| `indoor` | {live['depth received/s']} frames/s, latency p95 {live['arrival to publish p50 / p95 ms'].split('/')[-1].strip()} ms |",
        f"| forward, batch 1, 228x304, fp32 / bf16 | `depthfuse bench model --variant inductive --preset small --size 228x304` "
        f"| `small` inductive (ResNet-18) | {fs['fp32 ms']} / {fs['bf16 ms']} ms |",
        f"| forward, batch 1, 228x304, fp32 / bf16 | `depthfuse bench model --variant inductive --preset paper` "
        f"| `paper` inductive (ResNet-50) | {fp['fp32 ms']} / {fp['bf16 ms']} ms |",
        f"| training step, batch 8, 228x304, fp32 / bf16 | `depthfuse bench train --variant inductive --preset small` "
        f"| `small` inductive (ResNet-18) | {ts['fp32 s/step']} / {ts['bf16 s/step']} s |",
    ]
    bf16 = ("bf16 on its bf16 units" if m["avx512_bf16"]
            else "bf16 emulated, as the CPU has no bf16 units (`--precision auto` would pick fp32)")
    text = (
        "One run of each command (each figure the median of the command's repeated calls), "
        f"the machine otherwise as busy as its load says; {bf16}. Models: the shipped `indoor` "
        "and `outdoor`; fresh `small` and `paper` networks for the forward and training rows. "
        f"Machine: {describe(m)}. Made by `bash scripts/figures.sh`."
    )
    return "\n".join(lines) + "\n\n" + note(text)


def demo(out):
    m = load(f"{out}/demo/machine.json")
    planar = load(f"{out}/demo/summary.json")
    uniform = load(f"{out}/demo/summary_uniform200.json")
    order = [k for k in ["nearest", "ipbasic"] if k in planar] + \
        [k for k in planar if k not in ("nearest", "ipbasic")]
    lines = [
        "| model | RMSE planar (m) | REL planar | delta1 planar | RMSE uniform:200 (m) | REL uniform:200 | delta1 uniform:200 |",
        "|---|---|---|---|---|---|---|",
    ]
    for k in order:
        p, u = planar[k], uniform[k]
        lines.append(f"| {k} | {p['rmse']:.3f} | {p['rel']:.3f} | {p['delta1']:.3f} | "
                     f"{u['rmse']:.3f} | {u['rel']:.3f} | {u['delta1']:.3f} |")
    text = (
        "`depthfuse demo --out OUT/demo/run` (`summary.json`, `summary_uniform200.json`); "
        "`docs/img/demo_examples.png` is its `examples.png`. Models: the shipped `indoor` (inductive), nearest "
        f"fill, IP-Basic; precision auto = {auto_precision(m)} here. Machine: {describe(m)}. "
        "Made by `bash scripts/figures.sh`."
    )
    return "\n".join(lines) + "\n\n" + note(text)


BUILDERS = {"synthetic": synthetic, "real-frames": real_frames, "speed": speed, "demo": demo}


def replace_block(path, name, body):
    text = open(path).read()
    start, end = f"<!-- figures:{name} -->", f"<!-- /figures:{name} -->"
    if text.count(start) != 1 or text.count(end) != 1 or text.index(start) > text.index(end):
        sys.exit(f"{path}: needs one `{start}` ... `{end}` pair")
    a = text.index(start) + len(start)
    b = text.index(end)
    new = text[:a] + "\n\n" + body + "\n\n" + text[b:]
    if new != text:
        with open(path + ".tmp", "w") as f:
            f.write(new)
        os.replace(path + ".tmp", path)
    print(f"{path}: figures:{name} {'rewritten' if new != text else 'unchanged'}", file=sys.stderr)


def render(out, root, parts):
    for part in parts:
        if part not in BUILDERS:
            sys.exit(f"unknown part {part!r} (parts: {', '.join(BUILDERS)})")
    for part in parts:
        body = BUILDERS[part](out)
        for path, name in TARGETS[part]:
            replace_block(os.path.join(root, path), name, body)


def main():
    if len(sys.argv) == 2 and sys.argv[1] == "machine":
        json.dump(machine(), sys.stdout, indent=2)
        print()
    elif len(sys.argv) == 5 and sys.argv[1] == "render":
        render(sys.argv[2], sys.argv[3], [p for p in sys.argv[4].split(",") if p])
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
