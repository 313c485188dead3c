"""Evaluate trained models on the dsn-sim test sequences with the paper's metrics.

Depth (per scored image, over pixels with true depth, then averaged over images; depth in mm):
  sc-inv   sqrt(mean(z^2) - mean(z)^2), z = log(pred) - log(true)
  abs-rel  mean |pred - true| / true
  abs-inv  mean |1/pred - 1/true|, in 1/m
  sq-rel   mean (pred - true)^2 / true, mm
  RMSE     sqrt(mean (pred - true)^2), mm
  RMSE-log sqrt(mean (log pred - log true)^2)
  log10    mean |log10 pred - log10 true|
sc-inv per depth range: z minus its image mean, pooled over all scored images per range of true depth.
Two protocols:
  * paper: non-overlapping 10-frame windows, the state reset at each window's start; the last frame scored;
  * sequence: the whole sequence with the state carried from the first frame; every frame scored.
Pose (sequence protocol, frame 1 onwards): RPE, the per-frame error of the relative motion
(translation mm, rotation degrees, RMS over frames); ATE, the RMS position error of the chained
trajectory after a rigid (rotation + translation, no scale) alignment to the truth, mm.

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
import model as M  # noqa: E402

DEPTH_BINS = [(0, 10), (10, 20), (20, 40), (40, 80), (80, 150)]
DEPTH_KEYS = ("sc_inv", "abs_rel", "abs_inv", "sq_rel", "rmse", "rmse_log", "log10")


def depth_metrics(pred_mm: np.ndarray, true_mm: np.ndarray) -> dict:
    m = true_mm > 0
    p = np.asarray(pred_mm, dtype=np.float64)[m]
    t = np.asarray(true_mm, dtype=np.float64)[m]
    z = np.log(p) - np.log(t)
    return {
        "sc_inv": float(np.sqrt(max(np.mean(z**2) - np.mean(z) ** 2, 0.0))),
        "abs_rel": float(np.mean(np.abs(p - t) / t)),
        "abs_inv": float(np.mean(np.abs(1 / p - 1 / t)) * 1000.0),
        "sq_rel": float(np.mean((p - t) ** 2 / t)),
        "rmse": float(np.sqrt(np.mean((p - t) ** 2))),
        "rmse_log": float(np.sqrt(np.mean(z**2))),
        "log10": float(np.mean(np.abs(np.log10(p) - np.log10(t)))),
    }


def window_input(seq: D.Sequence, start: int, length: int, variant: str) -> torch.Tensor:
    """[T, 1, C, H, W] float input of frames start .. start+length-1."""
    idx = range(start, start + length)
    if variant == "stack":
        x = np.stack([D.stacked(seq.rgb, i, 10) for i in idx])
    else:
        x = seq.rgb[start : start + length]
    return torch.from_numpy(x).permute(0, 3, 1, 2).float().unsqueeze(1) / 255.0


def load_net(preset: str, variant: str, run: Path):
    import train as T

    net = T.make_model(preset, variant)
    path = run / "weights.pt" if run.is_dir() else run
    net.load_state_dict(torch.load(path, map_location="cpu"))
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

    def run(self, x: np.ndarray):
        state = {n: np.zeros(self.shapes[n], np.float32) for n in self.inputs[1:]}
        ds, ps = [], []
        for t in range(len(x)):
            out = dict(zip(self.outputs, self.sess.run(None, {"image": x[t], **state})))
            ds.append(out["disparity"][0, 0])
            ps.append(out["pose"][0])
            state = {n: out[f"{n}_out"] for n in self.inputs[1:]}
        return np.stack(ds), np.stack(ps)


@torch.no_grad()
def predict(net, variant, seq, start, length, bf16=False):
    """Disparity [T, H, W] and pose [T, 6] of frames start .. start+length-1, state reset at start."""
    import train as T

    x = window_input(seq, start, length, variant)
    if isinstance(net, OnnxNet):
        return net.run(x.numpy())
    d, p = T.run_window(net, variant, x, bf16)
    return d[:, 0, 0].numpy(), p[:, 0].numpy()


def align_rigid(a: np.ndarray, b: np.ndarray):
    """R, t minimising |R a + t - b| (Kabsch/Umeyama without scale), a and b [N, 3]."""
    ma, mb = a.mean(0), b.mean(0)
    h = (a - ma).T @ (b - mb)
    u, _, vt = np.linalg.svd(h)
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    r = vt.T @ s @ u.T
    return r, mb - r @ ma


def pose_metrics(pred_rel: np.ndarray, poses: np.ndarray) -> dict:
    n = len(poses)
    t_err, r_err = [], []
    traj = [poses[0]]
    for i in range(1, n):
        gt = np.linalg.inv(poses[i - 1]) @ poses[i]
        pr = D.motion_to_matrix(pred_rel[i])
        e = np.linalg.inv(gt) @ pr
        t_err.append(np.linalg.norm(e[:3, 3]))
        r_err.append(np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1))))
        traj.append(traj[-1] @ pr)
    est = np.stack([t[:3, 3] for t in traj])
    ref = poses[:, :3, 3]
    r, t = align_rigid(est, ref)
    ate = np.sqrt(np.mean(np.sum((est @ r.T + t - ref) ** 2, axis=1)))
    return {"rpe_t_mm": float(np.sqrt(np.mean(np.square(t_err)))), "rpe_r_deg": float(np.sqrt(np.mean(np.square(r_err)))),
            "ate_mm": float(ate)}


def evaluate(net, variant, seqs, window=10):
    paper, whole, poses = [], [], []
    bins = {b: [] for b in DEPTH_BINS}
    per_seq = {}
    for s in seqs:
        n = len(s.rgb)
        rows_p = []
        for start in range(0, n - window + 1, window):
            d, _ = predict(net, variant, s, start, window)
            rows_p.append(depth_metrics(1.0 / d[-1], s.depth[start + window - 1]))
        d, p = predict(net, variant, s, 0, n)
        rows_w = [depth_metrics(1.0 / d[i], s.depth[i]) for i in range(n)]
        for i in range(n):
            m = s.depth[i] > 0
            z = np.log(1.0 / d[i][m]) - np.log(s.depth[i][m])
            z = z - z.mean()
            tz = s.depth[i][m]
            for lo, hi in DEPTH_BINS:
                sel = (tz >= lo) & (tz < hi)
                bins[(lo, hi)].append(z[sel] ** 2)
        pm = pose_metrics(p, s.poses)
        paper += rows_p
        whole += rows_w
        poses.append(pm)
        per_seq[s.name] = {"paper_abs_rel": float(np.mean([r["abs_rel"] for r in rows_p])),
                           "seq_abs_rel": float(np.mean([r["abs_rel"] for r in rows_w])), **pm}
    mean = lambda rows, keys: {k: float(np.mean([r[k] for r in rows])) for k in keys}  # noqa: E731
    by_depth = {}
    for (lo, hi), parts in bins.items():
        v = np.concatenate(parts) if parts else np.zeros(0)
        by_depth[f"{lo}-{hi}"] = float(np.sqrt(v.mean())) if v.size else float("nan")
    return {"paper": mean(paper, DEPTH_KEYS), "sequence": mean(whole, DEPTH_KEYS),
            "pose": mean(poses, ("rpe_t_mm", "rpe_r_deg", "ate_mm")), "sc_inv_by_depth": by_depth,
            "per_sequence": per_seq, "frames_paper": len(paper), "frames_sequence": len(whole)}


def constant_baseline(seqs, train_median_disp: float):
    """A model that predicts one constant depth (the training median) and zero motion."""
    class Const:
        pass
    paper, whole, poses = [], [], []
    for s in seqs:
        for i in range(len(s.rgb)):
            r = depth_metrics(np.full(s.depth[i].shape, 1.0 / train_median_disp), s.depth[i])
            whole.append(r)
            if i % 10 == 9:
                paper.append(r)
        poses.append(pose_metrics(np.zeros((len(s.rgb), 6)), s.poses))
    mean = lambda rows, keys: {k: float(np.mean([r[k] for r in rows])) for k in keys}  # noqa: E731
    return {"paper": mean(paper, DEPTH_KEYS), "sequence": mean(whole, DEPTH_KEYS),
            "pose": mean(poses, ("rpe_t_mm", "rpe_r_deg", "ate_mm"))}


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
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    seqs = D.load_split(args.data, args.split, args.res == "half")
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
    hdr = f"{'model':<18} {'protocol':<9} " + " ".join(f"{k:>8}" for k in DEPTH_KEYS)
    print(hdr)
    for label, r in results.items():
        for proto in ("paper", "sequence"):
            print(f"{label:<18} {proto:<9} " + " ".join(f"{r[proto][k]:8.4f}" for k in DEPTH_KEYS))
    print(f"{'model':<18} {'RPE t mm':>9} {'RPE r deg':>9} {'ATE mm':>9}")
    for label, r in results.items():
        print(f"{label:<18} {r['pose']['rpe_t_mm']:9.3f} {r['pose']['rpe_r_deg']:9.3f} {r['pose']['ate_mm']:9.3f}")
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
        names = [f"{lo}-{hi}" for lo, hi in DEPTH_BINS]
        for label, r in results.items():
            if "sc_inv_by_depth" in r:
                ax.plot(names, [r["sc_inv_by_depth"][n] for n in names], marker="o", label=label)
        ax.set_xlabel("true depth (mm)")
        ax.set_ylabel("sc-inv")
        ax.set_title(f"sc-inv per depth range, {args.split} sequences (sequence protocol)")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=110)


if __name__ == "__main__":
    main()
