#!/usr/bin/env python3
"""The network of a depthfuse model in PyTorch, eager and compiled (inductor), timed beside
depthfuse's own forward pass in the same run.

    python scripts/torch_compare.py MODEL.pt [--threads 2] [--reps 20] [--depthfuse BIN --model NAME]
    python scripts/torch_compare.py MODEL.pt --inputs RGB.f32 SPARSE.f32 --out DEPTH.f32

The second form runs the replay alone on raw float32 inputs (little-endian, C order, (1, 3, H, W)
in [0, 1] and (1, 1, H, W) metres) and writes its depth, for tests to hold it to depthfuse.

MODEL.pt is `depthfuse export --checkpoint NAME --format torchscript --size HxW` (the network
traced by libtorch, BatchNorm folded, fp32). The PyTorch port is that graph replayed op by op:
the frozen TorchScript graph's nodes become calls of the same ATen operators with the same
weights, in a plain Python function, so PyTorch runs it eagerly and `torch.compile` (inductor)
can compile it; no second copy of the architecture to keep in step. The replay is checked
against the TorchScript module before anything is timed.

Rows: the replay eager, the replay compiled (inductor), the TorchScript module, each in fp32 and
bf16 (CPU autocast), NCHW input and channels-last input; with --depthfuse, `depthfuse bench
model --model NAME --size HxW` at the start and at the end of the run. Prints a markdown table,
milliseconds per batch-1 forward (median of --reps after warm-up), with GFLOP/s when --gflops is
given (the `GFLOPs` column of depthfuse's bench).
"""

import argparse
import atexit
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import warnings

# inductor's kernels compile into a fresh cache unless TORCHINDUCTOR_CACHE_DIR says otherwise:
# a compiled module reloaded from the shared default cache (/tmp/torchinductor_USER), written
# by an earlier run with other settings, crashed with a corrupted heap here.
if "TORCHINDUCTOR_CACHE_DIR" not in os.environ:
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="torch_compare_inductor_")
    atexit.register(shutil.rmtree, os.environ["TORCHINDUCTOR_CACHE_DIR"], True)

import torch  # noqa: E402  (after the cache is set: inductor reads it on import)

warnings.filterwarnings("ignore", category=FutureWarning)


def replay_program(module):
    """The frozen graph of `module` as a list of steps (operator, argument references, outputs)
    and its constants; inputs are the graph's inputs after `self`."""
    frozen = torch.jit.freeze(module.eval())
    graph = frozen.graph
    inputs = [v.debugName() for v in list(graph.inputs())[1:]]
    constants = {}
    steps = []
    for node in graph.nodes():
        kind = node.kind()
        outs = [v.debugName() for v in node.outputs()]
        if kind == "prim::Constant":
            constants[outs[0]] = node.output().toIValue()
            continue
        args = [v.debugName() for v in node.inputs()]
        if kind == "prim::ListConstruct":
            steps.append(("list", None, args, outs))
        elif kind == "prim::TupleConstruct":
            steps.append(("tuple", None, args, outs))
        elif kind.startswith("aten::"):
            # The overload the graph names, with its keyword-only arguments passed by name.
            schema = torch._C.parse_schema(node.schema())
            packet = getattr(torch.ops.aten, kind[len("aten::"):])
            op = getattr(packet, schema.overload_name or "default")
            names = [a.name if a.kwarg_only else None for a in schema.arguments]
            steps.append(("op", (op, names), args, outs))
        else:
            raise SystemExit(f"the replay does not know {kind} (node {node})")
    result = [v.debugName() for v in graph.outputs()]
    return inputs, constants, steps, result


def make_replay(module):
    inputs, constants, steps, result = replay_program(module)

    def forward(*xs):
        env = dict(constants)
        env.update(zip(inputs, xs))
        for what, op, args, outs in steps:
            vals = [env[a] for a in args]
            if what == "list":
                env[outs[0]] = list(vals)
            elif what == "tuple":
                env[outs[0]] = tuple(vals)
            else:
                fn, names = op
                positional = [v for v, n in zip(vals, names) if n is None]
                keywords = {n: v for v, n in zip(vals, names) if n is not None}
                out = fn(*positional, **keywords)
                if len(outs) == 1:
                    env[outs[0]] = out
                else:
                    for name, v in zip(outs, out):
                        env[name] = v
        out = [env[r] for r in result]
        return out[0] if len(out) == 1 else tuple(out)

    return forward


def median_ms(f, reps, warmup):
    for _ in range(warmup):
        f()
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def depthfuse_bench(binary, model, size):
    """depthfuse's own forward, fp32 and bf16 ms, from its bench table."""
    out = subprocess.run(
        [binary, "bench", "model", "--model", model, "--size", size, "--precision", "fp32,bf16"],
        check=True, capture_output=True, text=True,
    ).stdout
    for line in out.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 7 and re.fullmatch(r"\d+x\d+", cells[2] or ""):
            return float(cells[-3]), float(cells[-2]), float(cells[4])
    raise SystemExit(f"no forward row in depthfuse's bench output:\n{out}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("module")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--depthfuse", help="depthfuse binary, to time its forward in the same run")
    ap.add_argument("--model", default="indoor", help="the model depthfuse times (as exported)")
    ap.add_argument("--inputs", nargs=2, metavar=("RGB.f32", "SPARSE.f32"),
                    help="run the replay on these raw inputs and write --out, nothing timed")
    ap.add_argument("--out", help="with --inputs: the replay's depth, raw float32")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    module = torch.jit.load(args.module).eval()
    replay = make_replay(module)

    # Inputs of the module's size (its class name, depthfuse_HxW, says it): an image, and a
    # planar line of depths with a gap.
    m = re.fullmatch(r"depthfuse_(\d+)x(\d+)", module.original_name)
    if not m:
        raise SystemExit(f"{args.module}: not from `depthfuse export --format torchscript`")
    h, w = int(m.group(1)), int(m.group(2))
    if args.inputs:
        if not args.out:
            raise SystemExit("--inputs needs --out")
        import numpy as np

        def raw(path, shape):
            a = np.fromfile(path, dtype="<f4")
            if a.size != int(np.prod(shape)):
                raise SystemExit(f"{path}: {a.size} float32 values, expected {shape}")
            return torch.from_numpy(a.reshape(shape).copy())

        with torch.inference_mode():
            depth = replay(raw(args.inputs[0], (1, 3, h, w)), raw(args.inputs[1], (1, 1, h, w)))
        depth.numpy().astype("<f4").tofile(args.out)
        return 0
    gen = torch.Generator().manual_seed(0)
    rgb = torch.rand(1, 3, h, w, generator=gen)
    sparse = torch.zeros(1, 1, h, w)
    sparse[0, 0, h // 2, : w // 2 : 2] = 2.0 + torch.rand(len(range(0, w // 2, 2)), generator=gen)
    sparse[0, 0, h // 2, 3 * w // 4 :: 3] = 4.0

    with torch.inference_mode():
        want = module(rgb, sparse)
        got = replay(rgb, sparse)
    diff = (want - got).abs().max().item()
    if not diff <= 1e-4:
        raise SystemExit(f"the replay differs from the TorchScript module by {diff} m")
    print(f"replay == TorchScript module: max |difference| {diff:.2e} m over {want.numel()} pixels")

    before = None
    if args.depthfuse:
        before = depthfuse_bench(args.depthfuse, args.model, f"{h}x{w}")

    compiled = torch.compile(replay, backend="inductor", dynamic=False)
    rows = []
    for precision in ["fp32", "bf16"]:
        for layout in ["NCHW", "channels-last"]:
            fmt = torch.channels_last if layout == "channels-last" else torch.contiguous_format
            x = (rgb.contiguous(memory_format=fmt), sparse.contiguous(memory_format=fmt))

            def under(f):
                def g():
                    with torch.inference_mode(), torch.autocast(
                        "cpu", dtype=torch.bfloat16, enabled=precision == "bf16"
                    ):
                        f(*x)
                return g

            for name, f in [("PyTorch eager (replay)", replay), ("torch.compile inductor (replay)", compiled),
                            ("TorchScript module", module)]:
                warmup = 3 if "compile" in name else 2
                t0 = time.perf_counter()
                under(f)()  # the first call compiles
                first = time.perf_counter() - t0
                ms = median_ms(under(f), args.reps, warmup)
                rows.append((name, precision, layout, ms, first))
    after = None
    if args.depthfuse:
        after = depthfuse_bench(args.depthfuse, args.model, f"{h}x{w}")

    gflops = before[2] if before else None
    print(f"\n{h}x{w}, batch 1, {args.threads} threads, torch {torch.__version__}; median of {args.reps} (ms)")
    print("| forward | precision | input | ms | GFLOP/s |")
    print("|---|---|---|---|---|")
    for name, precision, layout, ms, _ in rows:
        rate = f"{gflops / ms * 1e3:.0f}" if gflops else "-"
        print(f"| {name} | {precision} | {layout} | {ms:.1f} | {rate} |")
    for label, r in [("start", before), ("end", after)]:
        if r:
            for precision, ms in [("fp32", r[0]), ("bf16", r[1])]:
                rate = f"{r[2] / ms * 1e3:.0f}"
                print(f"| depthfuse ({label} of the run) | {precision} | channels-last | {ms:.1f} | {rate} |")
    best_compiled = min(ms for name, _, _, ms, _ in rows if "compile" in name)
    if before and after:
        ours = min(before[0], before[1], after[0], after[1])
        print(f"\ndepthfuse's best / torch.compile's best: {ours / best_compiled:.2f}")


if __name__ == "__main__":
    sys.exit(main())
