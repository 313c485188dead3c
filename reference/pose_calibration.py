"""Per-axis calibration of a model's pose: the least-squares fit ``true = a * pred + b`` of the true
relative motion on the predicted one, per axis, over every frame with a pose target (the sequence
protocol of evaluate.py: the whole sequence, the state carried, reset at cuts).

For each axis (rx, ry, rz in rad; tx, ty, tz in mm) it prints the spread of the truth and of the
prediction, their correlation, the fit's a and b, and three RMS errors: the prediction's, zero
motion's and the refitted prediction's. A model with the right direction of motion and the wrong
size has a correlation near 1 and a far from 1; the refitted RMS is what a per-axis rescaling could
buy on these frames (fitted on the same frames: an upper bound, not a result).

    python reference/pose_calibration.py --data ../dsn-data --weights runs/c6/tiny-c4ft-s1/weights.pt [--split test]
    python reference/pose_calibration.py --data ../dsn-data --weights ... --fit-split val
    python reference/pose_calibration.py --data ../dsn-data --weights ... --fit-split val --fold OUT.pt

With ``--fit-split`` the fit is made on that split instead (held out) and applied to ``--split``,
and evaluate.py's pose metrics (RPE, ATE, correlations, per sequence then averaged) are printed
for the prediction, the refitted prediction and the zero-motion and mean-step baselines. The fit is
affine per axis, so it can be folded into the pose head's last 1x1 conv (weights times a, bias
times a plus b) without changing the graph. ``--fold OUT.pt`` does that and writes the calibrated
weights (a state_dict like weights.pt, for evaluate.py and export.py), after checking that the folded
network predicts ``a * pred + b`` on ``--split``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import data as D  # noqa: E402
import evaluate as E  # noqa: E402

AXES = ("rx rad", "ry rad", "rz rad", "tx mm", "ty mm", "tz mm")


def sequence_poses(net, seqs) -> list[np.ndarray]:
    """Per sequence, the predicted relative motion [T, 6] of every frame (sequence protocol)."""
    return [E.predict(net, "dsn", s, 0, len(s.rgb))[1] for s in seqs]


def frames(per_seq: list[np.ndarray], seqs) -> tuple[np.ndarray, np.ndarray]:
    """Predicted and true relative motion [N, 6] over the frames with a pose target."""
    preds, truth = [], []
    for p, s in zip(per_seq, seqs):
        true = D.window_motions(s.poses, 0, len(s.rgb))
        keep = ~E.no_target(s)
        preds.append(p[keep])
        truth.append(true[keep])
    return np.concatenate(preds), np.concatenate(truth)


def fit(pred: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per axis, the least-squares (a, b) of ``true = a * pred + b``."""
    ab = np.array([np.polyfit(pred[:, ax], true[:, ax], 1) for ax in range(6)])
    return ab[:, 0], ab[:, 1]


def fold(state_dict: dict, a: np.ndarray, b: np.ndarray) -> dict:
    """The weights with ``true = a * pred + b`` folded into the pose head's last 1x1 conv. The head is
    ``pose = mean(W f + c) * s`` (``s`` the model's fixed ``pose_scale``), so ``a * pose + b`` is the same
    head with ``W' = a W`` and ``c' = a c + b / s``, per output channel. Nothing else changes (the pose
    output is not fed back into the state)."""
    out = {k: v.clone() for k, v in state_dict.items()}
    s = out["pose_scale"].view(6).double()
    at, bt = torch.from_numpy(a).double(), torch.from_numpy(b).double()
    w = out["pose.weight"]
    out["pose.weight"] = (w.double() * at.view(6, 1, 1, 1)).to(w.dtype)
    c = out["pose.bias"]
    out["pose.bias"] = (c.double() * at + bt / s).to(c.dtype)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--weights", type=Path, required=True, help="a weights.pt or best.pt (or a run folder)")
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--split", default="test")
    ap.add_argument("--fit-split", help="fit on this split (held out) and apply the fit to --split")
    ap.add_argument("--fold", type=Path, help="with --fit-split: write the weights with the fit folded into the pose head")
    args = ap.parse_args()
    torch.set_num_threads(1)
    net = E.load_net(args.preset, "dsn", args.weights)
    seqs = D.load_split(args.data, args.split, False)
    per_seq = sequence_poses(net, seqs)
    pred, true = frames(per_seq, seqs)
    if args.fit_split:
        fseqs = D.load_split(args.data, args.fit_split, False)
        a, b = fit(*frames(sequence_poses(net, fseqs), fseqs))
        print(f"fit on the {args.fit_split} split: a = {np.round(a, 3).tolist()}, b = {np.round(b, 5).tolist()}")
        if args.fold:
            path = args.weights / "weights.pt" if args.weights.is_dir() else args.weights
            folded = fold(torch.load(path, map_location="cpu"), a, b)
            net.load_state_dict(folded)
            got = sequence_poses(net, seqs)
            err = max(float(np.max(np.abs(g - (p * a + b)))) for g, p in zip(got, per_seq))
            scale = max(float(np.max(np.abs(p * a + b))) for p in per_seq)
            if err > 1e-4 * scale:
                raise SystemExit(f"the folded head differs from the fit by {err:.3g} (outputs up to {scale:.3g})")
            torch.save(folded, args.fold)
            print(f"folded weights in {args.fold} (largest difference to a * pred + b on {args.split}: {err:.2g})")
        scored = E.score_poses({"model": per_seq, "refitted": [p * a + b for p in per_seq]}, seqs)
        rows = {**{E.BASELINE_LABELS[k]: v for k, v in E.baselines(seqs).items()}, **scored}
        print(f"{'':<20} " + " ".join(f"{E.POSE_LABELS[k]:>9}" for k in E.POSE_KEYS))
        for label, pm in rows.items():
            print(f"{label:<20} " + " ".join(f"{pm[k]:9.3f}" for k in E.POSE_KEYS))
        return
    print(f"{len(pred)} frames with a pose target, {args.split} split")
    print(f"{'axis':<7} {'sd true':>9} {'sd pred':>9} {'corr':>6} {'a':>7} {'b':>9} {'rms pred':>9} {'rms zero':>9} {'rms fit':>9}")
    fit_sq, pred_sq, zero_sq = [], [], []
    for ax, name in enumerate(AXES):
        p, t = pred[:, ax], true[:, ax]
        a, b = np.polyfit(p, t, 1)
        rp, rz, rf = (float(np.sqrt(np.mean(v**2))) for v in (p - t, t, a * p + b - t))
        print(f"{name:<7} {t.std():9.5f} {p.std():9.5f} {np.corrcoef(p, t)[0, 1]:6.3f} {a:7.3f} {b:9.5f} {rp:9.5f} {rz:9.5f} {rf:9.5f}")
        if ax < 3:
            pred_sq.append(rp**2)
            zero_sq.append(rz**2)
            fit_sq.append(rf**2)
    print(f"rotation, three axes pooled: RMS pred {np.sqrt(sum(pred_sq)):.5f}, zero motion {np.sqrt(sum(zero_sq)):.5f}, "
          f"refitted {np.sqrt(sum(fit_sq)):.5f} rad")


if __name__ == "__main__":
    main()
