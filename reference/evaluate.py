"""Evaluate trained models on the dsn-sim test sequences with the paper's metrics.

The metrics are reference/metrics.py's (numpy only; runtime/src/metrics.rs has the same definitions,
held to it by runtime/tests/metrics_parity.rs). Depth (per scored image, over pixels with true depth,
then averaged over images; depth in mm; d = log10(pred) - log10(true)):
  sc-inv        sqrt(mean(d^2) - mean(d)^2)              (log10)
  abs-rel       mean |pred - true| / true
  abs-inv       mean |1/pred - 1/true|, in 1/m
  sq-rel        mean (pred - true)^2 / true, mm
  RMSE          sqrt(mean (pred - true)^2), mm
  RMSE-log      sqrt(mean(d^2))                          (log10)
  log10         mean |d|
  sc-inv(ln), RMSE-log(ln): the same two with ln (ln 10 = 2.3026 times larger), labelled apart.
sc-inv per depth range: per image, d minus that image's own mean d over all its valid pixels, pooled
over all scored images per range of true depth ([0, 10), [10, 20), [20, 40), [40, 80), [80, inf) mm);
a range's value is sqrt(mean of its pooled squared centred d).
Protocols (the state is also reset after every cut listed in a sequence's jumps.txt, as the runtime does):
  * paper: non-overlapping 10-frame windows, the state reset at each window's start; the last frame scored;
  * sequence: the whole sequence with the state carried from the first frame; every frame scored;
  * sequence_state_reset_every_frame (DenseSLAMNet only): the same model with its state reset before
    every frame, every frame scored: what the state carried buys, within one model.
Pose (sequence protocol; frames with a pose target: not frame 0, not a frame after a cut): RPE, the
per-frame error of the relative motion (translation mm, rotation degrees, RMS over frames); ATE, the
RMS position error of the trajectory chained within each segment (cuts split segments) after a rigid
(rotation + translation, no scale) alignment per segment, mm; both per sequence, then averaged over
sequences. corr rx/ry/rz: Pearson correlation of predicted against true rotation angles, pooled over
the frames of all sequences. Beside the models, two baselines: zero motion (the identity every frame)
and mean step (the oracle constant: every frame predicts its sequence's mean true relative motion).
The pose table is printed twice: over the whole split (cuts included) and over its smooth sequences
(those without a cut; ``pose_smooth`` in the JSON, with its own baselines).
``--stride K`` scores every sequence as a board decimating its camera by K would show it: every
K-th frame (a cut between two kept frames resets the state at the second), baselines included.

    python reference/evaluate.py --data ../dsn-data --run tiny:dsn:runs/tiny-dsn [--run ...] \
        [--res full] [--json out.json] [--plot docs/training/sc_inv_by_depth.png]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import data as D  # noqa: E402
import metrics as MT  # noqa: E402
import model as M  # noqa: E402
from metrics import DEPTH_KEYS, DEPTH_LABELS, POSE_KEYS, POSE_LABELS, depth_metrics, pose_metrics  # noqa: E402,F401

DEPTH_BINS = list(zip(MT.DEPTH_EDGES_MM, MT.DEPTH_EDGES_MM[1:]))
BASELINE_LABELS = {"zero_motion": "zero motion", "mean_step": "mean step (oracle)"}


def window_input(seq: D.Sequence, start: int, length: int, variant: str) -> torch.Tensor:
    """[T, 1, C, H, W] float input of frames start .. start+length-1."""
    idx = range(start, start + length)
    if variant == "stack":
        x = np.stack([D.stacked(seq.rgb, i, 10) for i in idx])
    else:
        x = np.array(seq.rgb[start : start + length])  # a copy: the cache's frames are read-only maps
    return torch.from_numpy(x).permute(0, 3, 1, 2).float().unsqueeze(1) / 255.0


def load_net(preset: str, variant: str, run: Path, lstm_levels=None):
    """A trained model in eval mode. ``lstm_levels`` (the training's ``--lstm-levels``) is read from
    the weights when they have cells; a CNN-SINGLE or CNN-STACK model has none, and its pose branch
    sits at the levels it was trained with, so pass them (the default is model.LSTM_LEVELS)."""
    import train as T

    path = run / "weights.pt" if run.is_dir() else run
    weights = torch.load(path, map_location="cpu")
    levels = M.lstm_levels_from_weights(weights) or lstm_levels or M.LSTM_LEVELS
    net = T.make_model(preset, variant, M.pose_from_weights(weights), levels)
    net.load_state_dict(weights)
    net.eval()
    return net


class OnnxNet:
    """An exported one-step ONNX model run with onnxruntime, the state fed back frame to frame."""

    def __init__(self, path: Path, threads: int = 1):
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        self.sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        self.inputs = [i.name for i in self.sess.get_inputs()]
        self.shapes = {i.name: i.shape for i in self.sess.get_inputs()}
        self.outputs = [o.name for o in self.sess.get_outputs()]

    def run(self, x: np.ndarray, reset=None):
        zero = {n: np.zeros(self.shapes[n], np.float32) for n in self.inputs[1:]}
        state = zero
        ds, ps = [], []
        for t in range(len(x)):
            if reset is not None and reset[t]:
                state = zero
            out = dict(zip(self.outputs, self.sess.run(None, {"image": x[t], **state})))
            ds.append(out["disparity"][0, 0])
            ps.append(out["pose"][0])
            state = {n: out[f"{n}_out"] for n in self.inputs[1:]}
        return np.stack(ds), np.stack(ps)


@torch.no_grad()
def predict(net, variant, seq, start, length, bf16=False, every_frame=False):
    """Disparity [T, H, W] and pose [T, 6] of frames start .. start+length-1. The state is reset at
    ``start`` and after every cut (the sequence's jumps.txt), as the runtime resets it; with
    ``every_frame`` before every frame (the same model without its memory)."""
    import train as T

    x = window_input(seq, start, length, variant)
    reset = seq.cut_mask()[start : start + length].copy()
    reset[0] = True
    if every_frame:
        reset[:] = True
    if isinstance(net, OnnxNet):
        return net.run(x.numpy(), reset)
    d, p = T.run_window(net, variant, x, bf16, torch.from_numpy(reset).view(length, 1))
    return d[:, 0, 0].numpy(), p[:, 0].numpy()


def no_target(seq: D.Sequence) -> np.ndarray:
    """bool [N]: True where a frame has no pose target (frame 0 and the frame after each cut)."""
    return seq.cut_mask() if hasattr(seq, "cut_mask") else None


def pose_summary(rows: list, angles: list) -> dict:
    """RPE and ATE averaged over sequences; the rotation correlation pooled over all their frames."""
    out = {k: float(np.mean([r[k] for r in rows])) for k in ("rpe_t_mm", "rpe_r_deg", "ate_mm")}
    pe = np.concatenate([a[0] for a in angles]) if angles else np.zeros((0, 3))
    te = np.concatenate([a[1] for a in angles]) if angles else np.zeros((0, 3))
    for k, ax in enumerate("xyz"):
        out[f"corr_r{ax}"] = MT.pearson(pe[:, k], te[:, k])
    out["frames"] = int(sum(r["frames"] for r in rows))
    return out


def score_poses(preds: dict, seqs) -> dict:
    """{name: pose_summary} of per-sequence relative-motion predictions {name: [pred per sequence]}."""
    out = {}
    for name, per_seq in preds.items():
        rows, angles = [], []
        for p, s in zip(per_seq, seqs):
            rows.append(pose_metrics(p, s.poses, no_target(s)))
            angles.append(MT.rotation_angles(p, s.poses, no_target(s)))
        out[name] = pose_summary(rows, angles)
    return out


def baselines(seqs) -> dict:
    """The zero-motion and mean-step pose baselines of these sequences, as pose_summary."""
    preds = {k: [] for k in BASELINE_LABELS}
    for s in seqs:
        for k, v in MT.baseline_predictions(s.poses, no_target(s)).items():
            preds[k].append(v)
    return score_poses(preds, seqs)


def evaluate(net, variant, seqs, window=10):
    paper, whole, pred_poses, reset_rows = [], [], [], []
    by_range = MT.ScInvByRange()
    per_seq = {}
    for s in seqs:
        n = len(s.rgb)
        rows_p = []
        for start in range(0, n - window + 1, window):
            d, _ = predict(net, variant, s, start, window)
            rows_p.append(depth_metrics(1.0 / d[-1], s.depth[start + window - 1]))
        d, p = predict(net, variant, s, 0, n)
        rows_w = [depth_metrics(1.0 / d[i], s.depth[i]) for i in range(n)]
        if variant == "dsn":
            d1, _ = predict(net, variant, s, 0, n, every_frame=True)
            reset_rows += [depth_metrics(1.0 / d1[i], s.depth[i]) for i in range(n)]
        for i in range(n):
            by_range.add(1.0 / d[i], s.depth[i])
        pm = pose_metrics(p, s.poses, no_target(s))
        paper += rows_p
        whole += rows_w
        pred_poses.append(p)
        per_seq[s.name] = {"paper_abs_rel": float(np.mean([r["abs_rel"] for r in rows_p])),
                           "paper_sc_inv": float(np.mean([r["sc_inv"] for r in rows_p])),
                           "seq_abs_rel": float(np.mean([r["abs_rel"] for r in rows_w])),
                           "seq_sc_inv": float(np.mean([r["sc_inv"] for r in rows_w])), **pm,
                           "baselines": MT.pose_baselines(s.poses, no_target(s))}
    mean = lambda rows, keys: {k: float(np.mean([r[k] for r in rows])) for k in keys}  # noqa: E731
    out = {"paper": mean(paper, DEPTH_KEYS), "sequence": mean(whole, DEPTH_KEYS)}
    if reset_rows:
        out["sequence_state_reset_every_frame"] = mean(reset_rows, DEPTH_KEYS)
    smooth = [i for i, s in enumerate(seqs) if len(s.jumps) == 0]
    if smooth and len(smooth) < len(seqs):
        ss = [seqs[i] for i in smooth]
        out["pose_smooth"] = score_poses({"model": [pred_poses[i] for i in smooth]}, ss)["model"]
        out["pose_baselines_smooth"] = baselines(ss)
        out["smooth_sequences"] = [s.name for s in ss]
    return {**out,
            "pose": score_poses({"model": pred_poses}, seqs)["model"], "pose_baselines": baselines(seqs),
            "sc_inv_by_depth": by_range.by_label(), "per_sequence": per_seq,
            "frames_paper": len(paper), "frames_sequence": len(whole)}


def decimate(seq: D.Sequence, k: int) -> D.Sequence:
    """Every ``k``-th frame of ``seq`` (frame 0, k, 2k, ...); a jump anywhere between two kept
    frames becomes a jump before the second."""
    if k == 1:
        return seq
    kept = np.arange(0, len(seq.rgb), k)
    cut = seq.cut_mask()
    jumps = [j for j in range(1, len(kept)) if cut[kept[j - 1] + 1 : kept[j] + 1].any()]
    return D.Sequence(f"{seq.name}@{k}", seq.rgb[kept], seq.depth[kept], seq.poses[kept], seq.intrinsics,
                      np.array(jumps, dtype=np.int64))


def constant_baseline(seqs, train_median_disp: float):
    """A model that predicts one constant depth (the training median) and zero motion."""
    paper, whole = [], []
    for s in seqs:
        for i in range(len(s.rgb)):
            r = depth_metrics(np.full(s.depth[i].shape, 1.0 / train_median_disp), s.depth[i])
            whole.append(r)
            if i % 10 == 9:
                paper.append(r)
    mean = lambda rows, keys: {k: float(np.mean([r[k] for r in rows])) for k in keys}  # noqa: E731
    return {"paper": mean(paper, DEPTH_KEYS), "sequence": mean(whole, DEPTH_KEYS),
            "pose": baselines(seqs)["zero_motion"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--run", action="append", required=True,
                    help="PRESET:VARIANT:RUN_DIR_OR_WEIGHTS[:LABEL], or onnx:MODEL.onnx[:LABEL] (onnxruntime)")
    ap.add_argument("--res", choices=["half", "full"], default="full", help="full = 192x256, the export size")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path, help="PNG of sc-inv per depth range")
    ap.add_argument("--baseline", action="store_true", help="also score a constant-depth, zero-motion baseline")
    ap.add_argument("--stride", type=int, default=1,
                    help="score every K-th frame of each sequence, as a board decimating by K shows them")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    seqs = [decimate(s, args.stride) for s in D.load_split(args.data, args.split, args.res == "half")]
    print(f"{len(seqs)} {args.split} sequences, {sum(len(s.rgb) for s in seqs)} frames, "
          f"{seqs[0].rgb.shape[1]}x{seqs[0].rgb.shape[2]}", flush=True)
    results = {}
    if args.baseline:
        train = D.load_split(args.data, "train", True)
        med = float(np.median(np.concatenate([1.0 / s.depth[::10][s.depth[::10] > 0] for s in train])))
        results["constant"] = constant_baseline(seqs, med)
    for spec in args.run:
        parts = spec.split(":")
        if parts[0] == "onnx":
            variant, label = "dsn", parts[2] if len(parts) > 2 else Path(parts[1]).name
            net = OnnxNet(Path(parts[1]), args.threads)
        else:
            preset, variant, path = parts[0], parts[1], Path(parts[2])
            label = parts[3] if len(parts) > 3 else f"{preset}-{variant}"
            net = load_net(preset, variant, path)
        results[label] = evaluate(net, variant, seqs)
        print(f"{label}: evaluated", flush=True)
    hdr = f"{'model':<18} {'protocol':<9} " + " ".join(f"{DEPTH_LABELS[k]:>12}" for k in DEPTH_KEYS)
    print(hdr)
    for label, r in results.items():
        for proto in ("paper", "sequence", "sequence_state_reset_every_frame"):
            if proto not in r:
                continue
            print(f"{label:<18} {proto:<9} " + " ".join(f"{r[proto][k]:12.4f}" for k in DEPTH_KEYS))
    print(f"{'model':<18} " + " ".join(f"{POSE_LABELS[k]:>9}" for k in POSE_KEYS))
    pose_rows = {}
    base = next((r["pose_baselines"] for r in results.values() if "pose_baselines" in r), None)
    if base is not None:
        pose_rows.update({BASELINE_LABELS[k]: v for k, v in base.items()})
    pose_rows.update({label: r["pose"] for label, r in results.items()})
    for label, pm in pose_rows.items():
        print(f"{label:<18} " + " ".join(f"{pm[k]:9.3f}" for k in POSE_KEYS))
    smooth = {label: r for label, r in results.items() if "pose_smooth" in r}
    if smooth:
        first = next(iter(smooth.values()))
        print(f"smooth sequences (no cut: {', '.join(first['smooth_sequences'])})")
        print(f"{'model':<18} " + " ".join(f"{POSE_LABELS[k]:>9}" for k in POSE_KEYS))
        rows = {BASELINE_LABELS[k]: v for k, v in first["pose_baselines_smooth"].items()}
        rows.update({label: r["pose_smooth"] for label, r in smooth.items()})
        for label, pm in rows.items():
            print(f"{label:<18} " + " ".join(f"{pm[k]:9.3f}" for k in POSE_KEYS))
    for label, r in results.items():
        if "sc_inv_by_depth" in r:
            print(f"{label:<18} sc-inv by depth (mm): " + ", ".join(f"{k}: {v:.4f}" for k, v in r["sc_inv_by_depth"].items()))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.5))
        names = [MT.range_label(lo, hi) for lo, hi in DEPTH_BINS]
        for label, r in results.items():
            if "sc_inv_by_depth" in r:
                ax.plot(names, [r["sc_inv_by_depth"][n] for n in names], marker="o", label=label)
        ax.set_xlabel("true depth (mm)")
        ax.set_ylabel("sc-inv (log10)")
        ax.set_title(f"sc-inv per depth range, {args.split} sequences (sequence protocol)")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=110)


if __name__ == "__main__":
    main()
