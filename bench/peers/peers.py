#!/usr/bin/env python3
"""Times ONNX Runtime, OpenVINO, tract and dsn on the same DenseSLAMNet ONNX models, in one run.

    python bench/peers/peers.py [--presets tiny,edge,paper] [--threads 1,2] [--steps 21] [--warmup 3]
                                [--work /tmp/dsn-peers] [--calib-frames 32]

Normally started by bench/peers/run.sh, which builds tract_bench and the core's network benchmark
first. Batch 1, 192x256, one step per call with the LSTM state fed back; every figure is the median
of --steps timed steps after --warmup untimed ones. Prints a markdown table on stdout.
"""

from __future__ import annotations

import argparse
import glob
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
VAL = Path(os.environ.get("DSN_VAL", "/work/dsn-data/val"))
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", "/work/target-peers"))


def log(*a):
    print(*a, file=sys.stderr, flush=True)


# ---------------------------------------------------------------- inputs


def model_inputs(path: Path):
    """(name, shape) of every graph input, from the ONNX file."""
    import onnx

    m = onnx.load(str(path), load_external_data=False)
    inits = {i.name for i in m.graph.initializer}
    out = []
    for i in m.graph.input:
        if i.name in inits:
            continue
        out.append((i.name, [d.dim_value for d in i.type.tensor_type.shape.dim]))
    return out


def zero_feed(inputs, image):
    feed = {}
    for name, shape in inputs:
        feed[name] = image if name == "image" else np.zeros(shape, np.float32)
    return feed


def val_frames(n: int):
    """Up to n frames of the validation split, spread over its sequences, as [1,3,192,256] f32 in [0,1]."""
    from PIL import Image

    seqs = sorted(glob.glob(str(VAL / "seq*")))
    if not seqs:
        raise SystemExit(f"no validation sequences under {VAL} (reference/make_data.sh renders them)")
    per = max(1, n // len(seqs))
    files = []
    for s in seqs:
        pngs = sorted(glob.glob(os.path.join(s, "rgb", "*.png")))
        step = max(1, len(pngs) // per)
        files += pngs[::step][:per]
    frames = []
    for f in files[:n]:
        a = np.asarray(Image.open(f).convert("RGB"), np.float32) / 255.0
        assert a.shape == (192, 256, 3), (f, a.shape)
        frames.append(np.ascontiguousarray(a.transpose(2, 0, 1)[None]))
    return frames


def bench_image():
    return val_frames(1)[0]


# ---------------------------------------------------------------- quantization (onnxruntime's own)


def renamed_for_quantizer(src: Path, dst: Path) -> Path:
    """The same model with initializers named like the quantizer's own tensors renamed.

    The quantizer names the scale of tensor T `T_scale`; the models carry an initializer `pose_scale`
    (the pose head's output scale), which then collides with the scale it makes for output `pose`.
    """
    import onnx

    m = onnx.load(str(src))
    clash = {i.name for i in m.graph.initializer if i.name.endswith(("_scale", "_zero_point"))}
    if not clash:
        return src
    for i in m.graph.initializer:
        if i.name in clash:
            i.name = i.name + "_const"
    for n in m.graph.node:
        for k, x in enumerate(n.input):
            if x in clash:
                n.input[k] = x + "_const"
    onnx.save(m, str(dst))
    return dst


def make_qdq(src: Path, dst: Path, n_calib: int):
    """Static int8 QDQ with per-channel weights, calibrated on validation frames (zero states)."""
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

    if dst.exists() and dst.stat().st_mtime > src.stat().st_mtime:
        log(f"  qdq: reusing {dst}")
        return
    inputs = model_inputs(src)
    frames = val_frames(n_calib)
    src = renamed_for_quantizer(src, dst.with_name(dst.stem + ".src.onnx"))

    class Reader(CalibrationDataReader):
        def __init__(self):
            self.it = iter(frames)

        def get_next(self):
            f = next(self.it, None)
            return None if f is None else zero_feed(inputs, f)

    t = time.time()
    quantize_static(
        str(src),
        str(dst),
        Reader(),
        quant_format=QuantFormat.QDQ,
        per_channel=True,
        activation_type=QuantType.QUInt8,
        weight_type=QuantType.QInt8,
        use_external_data_format=src.stat().st_size > 1.5e9,
    )
    log(f"  qdq: {dst} from {len(frames)} frames in {time.time() - t:.0f} s")


# ---------------------------------------------------------------- engines


def loop(run, inputs, image, steps, warmup):
    """Runs steps with the state fed back (output lstmK_x_out -> input lstmK_x); median ms."""
    feed = zero_feed(inputs, image)
    times = []
    for i in range(warmup + steps):
        t = time.perf_counter()
        outs = run(feed)
        dt = (time.perf_counter() - t) * 1e3
        fed = 0
        for name, value in outs.items():
            if name.endswith("_out") and name[:-4] in feed:
                feed[name[:-4]] = np.ascontiguousarray(value, np.float32)
                fed += 1
        assert fed == len(feed) - 1, f"not every state input is fed back: outputs {list(outs)}"
        if i >= warmup:
            times.append(dt)
    return statistics.median(times)


def ort_time(path: Path, threads: int, steps, warmup):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    names = [o.name for o in sess.get_outputs()]

    def run(feed):
        return dict(zip(names, sess.run(names, feed)))

    return loop(run, model_inputs(path), bench_image(), steps, warmup)


def ov_time(path: Path, threads: int, steps, warmup, f32_hint: bool):
    import openvino as ov

    core = ov.Core()
    cfg = {"INFERENCE_NUM_THREADS": threads, "PERFORMANCE_HINT": "LATENCY", "NUM_STREAMS": 1}
    if f32_hint:
        cfg["INFERENCE_PRECISION_HINT"] = "f32"  # else bf16/AMX on CPUs that have it
    compiled = core.compile_model(str(path), "CPU", cfg)
    req = compiled.create_infer_request()
    names = [o.get_any_name() for o in compiled.outputs]

    def run(feed):
        res = req.infer(feed)
        return {n: res[compiled.output(n)] for n in names}

    return loop(run, model_inputs(path), bench_image(), steps, warmup)


def tract_time(path: Path, steps, warmup):
    exe = TARGET / "release" / "tract_bench"
    out = subprocess.run([str(exe), str(path), str(steps), str(warmup)], check=True, capture_output=True, text=True).stdout
    m = re.search(r"median_ms=([0-9.]+)", out)
    return float(m.group(1))


def dsn_times(threads: int, steps: int, tier: str):
    """{(preset, precision): median ms} from the core's network benchmark (f32 path and int8 on `tier`:
    a tier name, or best, the fastest this CPU runs)."""
    cmd = ["cargo", "bench", "-q", "-p", "dsn-core", "--bench", "network", "--",
           str(steps), "--tier", tier, "--threads", str(threads)]
    env = dict(os.environ, CARGO_TARGET_DIR=str(TARGET))
    log("  $ " + " ".join(cmd))
    out = subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True, text=True).stdout
    log("    " + out.strip().replace("\n", "\n    "))
    res = {}
    for line in out.splitlines():
        # blob tier GMAC median min GMAC/s
        m = re.match(r"^(\S+)\s+(\S+)\s+([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)\s*$", line)
        if not m:
            continue
        blob = m.group(1)
        preset, prec = (blob[:-5], "int8") if blob.endswith("-int8") else (blob, "f32")
        res[(preset, prec)] = float(m.group(4))
        if prec == "int8":
            res[(preset, "tier")] = m.group(2)
    return res


# ---------------------------------------------------------------- main


def paper_onnx(work: Path):
    """tests/data/paper.onnx if present, else exported on demand (reference/export.py, as make_paper.sh does)."""
    p = DATA / "paper.onnx"
    if p.exists():
        return p, None
    w = work / "paper.onnx"
    if w.exists():
        return w, None
    try:
        import torch  # noqa: F401
    except ImportError:
        return None, "no tests/data/paper.onnx and no torch to make it (reference/make_paper.sh)"
    log("  exporting the paper preset (reference/export.py --preset paper --seed 3, as reference/make_paper.sh)")
    r = subprocess.run([sys.executable, str(ROOT / "reference" / "export.py"), "--preset", "paper", "--seed", "3",
                        "-o", str(w)], capture_output=True, text=True)
    if r.returncode != 0:
        return None, "paper export failed: " + (r.stderr.strip().splitlines() or ["?"])[-1]
    return w, None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", default="tiny,edge,paper")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--steps", type=int, default=21)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--calib-frames", type=int, default=32)
    ap.add_argument("--work", default="/tmp/dsn-peers")
    ap.add_argument("--dsn-tier", default="best", help="dsn's int8 kernel tier: a name or best (the fastest this CPU runs)")
    a = ap.parse_args()
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    presets = a.presets.split(",")
    threads = [int(t) for t in a.threads.split(",")]

    try:
        import openvino as ov

        ov_ok, ov_why = True, None
    except ImportError as e:
        ov_ok, ov_why = False, f"openvino not installed ({e})"

    notes = []
    models = {}
    for p in presets:
        if p == "paper":
            path, why = paper_onnx(work)
            if path is None:
                notes.append(f"paper skipped: {why}")
                continue
        else:
            path = DATA / f"{p}.onnx"
        models[p] = path

    rows = []  # (engine, precision, threads, preset, ms or None, note)
    for p, path in models.items():
        log(f"{p}: {path}")
        qdq = work / f"{p}.qdq.onnx"
        try:
            make_qdq(path, qdq, a.calib_frames)
        except Exception as e:  # noqa: BLE001
            notes.append(f"{p}: quantize_static failed: {e}")
            qdq = None
        for t in threads:
            log(f"  ort f32 t={t}")
            rows.append(("onnxruntime", "f32", t, p, ort_time(path, t, a.steps, a.warmup), ""))
            if qdq:
                log(f"  ort int8 t={t}")
                rows.append(("onnxruntime", "int8 QDQ", t, p, ort_time(qdq, t, a.steps, a.warmup), ""))
            if ov_ok:
                log(f"  ov f32 t={t}")
                rows.append(("openvino", "f32", t, p, ov_time(path, t, a.steps, a.warmup, True), ""))
                if qdq:
                    log(f"  ov int8 t={t}")
                    rows.append(("openvino", "int8 QDQ", t, p, ov_time(qdq, t, a.steps, a.warmup, False), ""))
            else:
                rows.append(("openvino", "f32", t, p, None, ov_why))
                rows.append(("openvino", "int8 QDQ", t, p, None, ov_why))
        log(f"  tract f32 t=1")
        rows.append(("tract", "f32", 1, p, tract_time(path, a.steps, a.warmup), "single-threaded"))

    for t in threads:
        d = dsn_times(t, a.steps, a.dsn_tier)
        for p in models:
            if (p, "int8") in d:
                rows.append(("dsn", f"int8 ({d[(p, 'tier')]})", t, p, d[(p, "int8")], ""))
            else:
                rows.append(("dsn", f"int8 ({a.dsn_tier})", t, p, None, "no int8 blob of this preset"))
            if (p, "f32") in d:
                rows.append(("dsn", "f32 (best float tier)", t, p, d[(p, "f32")], ""))

    dsn8 = {(r[3], r[2]): r[4] for r in rows if r[0] == "dsn" and r[1].startswith("int8") and r[4]}
    ov8 = {(r[3], r[2]): r[4] for r in rows if r[0] == "openvino" and r[1] == "int8 QDQ" and r[4]}

    order = {p: i for i, p in enumerate(presets)}
    rows.sort(key=lambda r: (order[r[3]], r[2], r[0] != "dsn", r[0], r[1]))
    print(f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average before/after: {LOAD0} / {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"{a.steps} timed steps after {a.warmup} warm-up, median")
    print()
    print("| engine | precision | threads | preset | median ms | engine / dsn int8 | note |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for eng, prec, t, p, ms, note in rows:
        base = dsn8.get((p, t))
        ms_s = f"{ms:.2f}" if ms is not None else "n/a"
        ratio = f"{ms / base:.2f}x" if (ms and base) else "n/a"
        print(f"| {eng} | {prec} | {t} | {p} | {ms_s} | {ratio} | {note} |")
    print()
    print("| preset | threads | dsn int8 ms | OpenVINO int8 ms | dsn int8 / OpenVINO int8 | dsn speed-up over OpenVINO int8 |")
    print("| --- | --- | --- | --- | --- | --- |")
    for p in models:
        for t in threads:
            d, o = dsn8.get((p, t)), ov8.get((p, t))
            if d and o:
                print(f"| {p} | {t} | {d:.2f} | {o:.2f} | {d / o:.2f} | {o / d:.2f}x |")
            else:
                print(f"| {p} | {t} | {d and f'{d:.2f}' or 'n/a'} | {o and f'{o:.2f}' or 'n/a'} | n/a | n/a |")
    for n in notes:
        print(f"\n- {n}")


LOAD0 = " ".join(f"{x:.2f}" for x in os.getloadavg())

if __name__ == "__main__":
    main()
