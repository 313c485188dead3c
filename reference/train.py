"""Train DenseSLAMNet (or the ablation's CNN-SINGLE / CNN-STACK) on dsn-sim sequences.

The paper's training (shared DESIGN section 2): windows of ``--window`` (10) frames, the ConvLSTM state
starting at zero and carried through the window, the loss on every frame:

    loss = 500 * L1(disparity) + 1000 * L_grad(disparity) + 500 * L_rot + 100 * L_trans

* L1(disparity): mean over valid pixels of |d - d*|, disparity in 1/cm (d* = 1 / depth, depth 0 = invalid
  is masked: the round field of view's black corners and lumen beyond the far limit).
* L_grad: the scale-invariant gradient loss of DeMoN at steps h = 1, 2, 4, 8, 16:
  g_h(f)(i, j) = ((f(i, j+h) - f(i, j)) / (|f(i, j+h)| + |f(i, j)|), (f(i+h, j) - f(i, j)) / (...)),
  summed over h of the mean (over pixels whose three taps are valid) of || g_h(d) - g_h(d*) ||_2.
* L_rot: the paper's ``sum_t ||r_t - r*_t||_2``, the Euclidean norm of the rotation error (rx, ry, rz in
  rad), not its square, as a mean over the frames that have a pose target; L_trans the same for
  (tx, ty, tz) in cm. With the norm, every frame's pose gradient has the same size whatever its error,
  so the rare large motions (random-motion sequences, near-jumps) cannot outweigh the common small
  ones as they did with the square (where they held about 99 % of the rotation error and the best
  constant won). Lengths are in cm in the loss (the network's outputs stay in mm and 1/mm) so that
  disparities are of order 0.1 to 1 and steps of order 0.1.
* Targets: the current camera in the previous camera's frame. Frames where the state is reset (a
  window's first frame, and every frame after a jump or cut listed in the sequence's jumps.txt, as the
  runtime resets there) have no pose target: there is no previous frame the state knows. At a jump
  inside a window the DenseSLAMNet state is zeroed, as the runtime does. CNN-STACK sees the previous
  frames in its stack, so only a sequence's first frame and jumps have no target for it.
* The pose head's outputs are normalised: the model multiplies them by ``model.POSE_SCALE``, about the
  standard deviation of each component over the training motions, so the head regresses values of
  order 1.
* Intrinsics are uniform at every training resolution, as the paper requires: ``--res crop`` (the
  default) trains on random 96x128 crops of the 192x256 frames (same focal length, a quarter of the
  cost; the crop stays fixed through a window), ``--res full`` on whole frames. Validation always runs
  on whole 192x256 frames.
* Adam (0.9, 0.999), lr 2e-4 (``--lr``), times 0.9 every 10k steps (``--decay-every``); both cores
  (``--threads 2``).

Variants (``--variant``): ``dsn`` DenseSLAMNet; ``single`` CNN-SINGLE (the cells replaced by plain
convs, one frame in); ``stack`` CNN-STACK (no cells, 30 input channels: the current frame and the
nine before it). ``--pose-from`` picks the pose head (model.POSE_FROM).

``--init WEIGHTS`` starts a new run from trained weights (a fresh optimiser), e.g. to fine-tune at
``--res full``. SIGTERM stops a run cleanly after the current step, with a checkpoint; a checkpoint is
also written every ``--ckpt-every-s`` seconds. Runs are resumable: ``--out RUN`` holds ckpt.pt (model,
optimiser, step, RNG), weights.pt (the model's state_dict, what export.py --checkpoint reads), best.pt
(the weights of the best validation abs-rel so far), best_joint.pt (the best by depth and pose
together, ``joint_score``) and log.csv; starting again with the same
``--out`` (or ``--resume``, which insists that a checkpoint exists) continues from the checkpoint.

``--ema DECAY`` (e.g. 0.999) also keeps an exponential moving average of the weights (and buffers),
updated after every step: ``ema = DECAY * ema + (1 - DECAY) * weights``. Each validation then scores
the average as well (``log_ema.csv``: the step, the decay and the four validation figures) and
keeps ``ema.pt``, ``best_ema.pt`` and ``best_joint_ema.pt`` beside the raw files. The average does not train; it smooths the step-to-step
wander of the weights, where a single checkpoint's depth scale moves a lot (validation abs-rel
0.073 to 0.098 between neighbouring checkpoints of one run). A checkpoint without an average (a run
started without ``--ema``) starts it from the current weights.

    python reference/train.py --preset tiny --variant dsn --data ../dsn-data --out runs/tiny-dsn \
        --steps 3000 --batch 2
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
import data as D  # noqa: E402
import model as M  # noqa: E402

WEIGHTS = {"disp": 500.0, "grad": 1000.0, "rot": 500.0, "trans": 100.0}
GRAD_STEPS = (1, 2, 4, 8, 16)
STACK = 10
#: Length unit of the loss, mm (cm): disparity in 1/cm, translation in cm.
TRANS_UNIT_MM = 10.0


#: Crop size of ``--res crop`` (rows, columns).
CROP = (96, 128)


def make_model(preset: str, variant: str, pose_from: str = "lstm", lstm_levels=M.LSTM_LEVELS) -> M.DenseSLAMNet:
    return M.DenseSLAMNet(preset, in_channels=3 * STACK if variant == "stack" else 3, lstm=variant == "dsn",
                          pose_from=pose_from, lstm_levels=tuple(lstm_levels))


def grad_loss(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Scale-invariant gradient loss, [N, 1, H, W] disparity maps and a bool mask."""
    total = pred.new_zeros(())
    for h in GRAD_STEPS:
        if h >= pred.shape[-1] or h >= pred.shape[-2]:
            continue

        def g(f):
            gx = (f[..., :-h, h:] - f[..., :-h, :-h]) / (f[..., :-h, h:].abs() + f[..., :-h, :-h].abs() + 1e-6)
            gy = (f[..., h:, :-h] - f[..., :-h, :-h]) / (f[..., h:, :-h].abs() + f[..., :-h, :-h].abs() + 1e-6)
            return gx, gy

        m = valid[..., :-h, :-h] & valid[..., :-h, h:] & valid[..., h:, :-h]
        px, py = g(pred)
        tx, ty = g(gt)
        err = torch.sqrt((px - tx) ** 2 + (py - ty) ** 2 + 1e-12)
        total = total + (err * m).sum() / m.sum().clamp(min=1)
    return total


def frame_losses(disp, pose, gt_disp, valid, gt_pose, has_pose):
    """Per-term losses for a batch of frames (disp [N,1,H,W], pose [N,6], has_pose [N] bool: the
    frames with a pose target)."""
    disp = disp.float()
    pose = pose.float()
    l1 = ((disp - gt_disp).abs() * valid).sum() / valid.sum().clamp(min=1) * TRANS_UNIT_MM
    lg = grad_loss(disp, gt_disp, valid)
    w = has_pose.float()
    n = w.sum().clamp(min=1)
    # The Euclidean norm of the error, not its square (the paper's L_rot and L_trans); the epsilon
    # keeps the gradient finite at zero error.
    lr = (torch.sqrt(((pose[:, :3] - gt_pose[:, :3]) ** 2).sum(dim=1) + 1e-12) * w).sum() / n
    lt = (torch.sqrt((((pose[:, 3:] - gt_pose[:, 3:]) / TRANS_UNIT_MM) ** 2).sum(dim=1) + 1e-12) * w).sum() / n
    return {"disp": l1, "grad": lg, "rot": lr, "trans": lt}


class Windows:
    """Random training windows from a list of sequences (uint8 frames kept in memory)."""

    def __init__(self, seqs: list[D.Sequence], window: int, variant: str, rng: np.random.Generator,
                 crop: tuple[int, int] | None = None, strides: tuple[int, ...] = (1,)):
        self.strides = tuple(int(v) for v in strides)
        assert self.strides and min(self.strides) >= 1, f"frame strides must be >= 1, got {strides}"
        self.seqs = [s for s in seqs if len(s.rgb) >= (window - 1) * max(self.strides) + 1]
        self.window = window
        self.variant = variant
        self.rng = rng
        self.crop = crop
        # Relative motions of every frame (identity at a sequence's first frame) and where the state
        # is reset (frame 0 and after every jump).
        self.motions = [np.concatenate([np.zeros((1, 6)), D.window_motions(s.poses, 0, len(s.rgb))[1:]]) for s in self.seqs]
        self.cuts = [s.cut_mask() for s in self.seqs]

    def sample(self, batch: int):
        """[T, B, ...] tensors: image, disparity target (1/mm), valid mask, pose target, reset (bool
        [T, B]: the state is zeroed before this frame) and has_pose (bool [T, B])."""
        imgs, disps, valids, poses, resets, has = [], [], [], [], [], []
        for _ in range(batch):
            k = int(self.rng.integers(len(self.seqs)))
            s = self.seqs[k]
            # The frame stride: the network sees every stride-th frame, as a board that decimates
            # its camera would; the pose target is the motion between the frames it sees.
            stride = 1
            if len(self.strides) > 1 and self.variant != "stack":
                stride = self.strides[int(self.rng.integers(len(self.strides)))]
            span = (self.window - 1) * stride + 1
            start = int(self.rng.integers(0, len(s.rgb) - span + 1))
            idx = np.arange(start, start + span, stride)
            cuts = self.cuts[k]
            # The state is reset before a frame if a cut lies anywhere since the previous frame seen.
            reset = np.array([cuts[i] if j == 0 else bool(cuts[idx[j - 1] + 1 : i + 1].any()) for j, i in enumerate(idx)])
            if self.variant == "stack":
                # The stack sees the frames before the window: only cuts break it.
                img = np.stack([D.stacked(s.rgb, i, STACK) for i in idx])
            else:
                img = s.rgb[idx]
                reset[0] = True
            d = s.depth[idx]
            if self.crop:
                ch, cw = self.crop
                y0 = int(self.rng.integers(0, d.shape[1] - ch + 1))
                x0 = int(self.rng.integers(0, d.shape[2] - cw + 1))
                img = img[:, y0 : y0 + ch, x0 : x0 + cw]
                d = d[:, y0 : y0 + ch, x0 : x0 + cw]
            valid = d > 0
            imgs.append(img)
            disps.append(np.where(valid, 1.0 / np.maximum(d, 1e-6), 0.0))
            valids.append(valid)
            if stride == 1:
                poses.append(self.motions[k][idx])
            else:
                poses.append(np.stack([np.zeros(6)] + [D.relative_motion(s.poses[a], s.poses[b]) for a, b in zip(idx[:-1], idx[1:])]))
            resets.append(reset)
            has.append(~reset)
        # [T, B, C, H, W] etc.
        img = torch.from_numpy(np.stack(imgs, axis=1)).permute(0, 1, 4, 2, 3).float() / 255.0
        disp = torch.from_numpy(np.stack(disps, axis=1)).float().unsqueeze(2)
        valid = torch.from_numpy(np.stack(valids, axis=1)).unsqueeze(2)
        pose = torch.from_numpy(np.stack(poses, axis=1)).float()
        reset = torch.from_numpy(np.stack(resets, axis=1))
        has_pose = torch.from_numpy(np.stack(has, axis=1))
        return img, disp, valid, pose, reset, has_pose


def run_window(net, variant, img, bf16: bool, reset=None):
    """Forward a [T, B, C, H, W] window; returns per-frame disparity [T, B, 1, H, W] and pose [T, B, 6].
    The state starts at zero; ``reset`` (bool [T, B], optional) zeroes it again before those frames."""
    t_len, b = img.shape[:2]
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        if variant == "dsn":
            state = net.zero_state(b, img.shape[3], img.shape[4])
            ds, ps = [], []
            for t in range(t_len):
                if reset is not None and t > 0 and bool(reset[t].any()):
                    keep = (~reset[t]).float().view(b, 1, 1, 1)
                    state = [x * keep for x in state]
                d, p, *state = net(img[t], *state)
                ds.append(d)
                ps.append(p)
            return torch.stack(ds).float(), torch.stack(ps).float()
        d, p = net(img.flatten(0, 1))
        return d.float().view(t_len, b, *d.shape[1:]), p.float().view(t_len, b, 6)


def total_loss(terms):
    return sum(WEIGHTS[k] * v for k, v in terms.items())


@torch.no_grad()
def validate(net, variant, seqs, window, bf16):
    """On whole validation frames: mean abs-rel and sc-inv of the last frame of each 10-frame window
    (the paper protocol), and the pose RPE of every frame of those windows with a pose target, as
    metrics.pose_metrics defines it (translation mm, rotation angle in rad, RMS pooled over the
    frames), with the runtime's resets at jumps."""
    import evaluate as E
    import metrics as MT

    net.eval()
    rows, t_err, r_err = [], [], []
    for s in seqs:
        cuts = s.cut_mask()
        for start in range(0, len(s.rgb) - window + 1, window):
            img = E.window_input(s, start, window, variant)
            reset = cuts[start : start + window].copy()
            reset[0] = True
            d, p = run_window(net, variant, img, bf16, torch.from_numpy(reset).view(window, 1))
            rows.append(E.depth_metrics(1.0 / d[-1, 0, 0].numpy(), s.depth[start + window - 1]))
            pred = MT.as_motion_matrices(p[:, 0].numpy())
            true = MT.relative_poses(s.poses[start : start + window])
            for t in np.flatnonzero(MT.target_mask(window, reset)):
                e = MT.rigid_inv(true[t]) @ pred[t]
                t_err.append(float(np.sum(e[:3, 3] ** 2)))
                r_err.append(MT.rotation_angle(e[:3, :3]) ** 2)
    net.train()
    out = {k: float(np.nanmean([r[k] for r in rows])) for k in ("abs_rel", "sc_inv")}
    out["rpe_t_mm"] = float(np.sqrt(np.mean(t_err))) if t_err else float("nan")
    out["rpe_r_rad"] = float(np.sqrt(np.mean(r_err))) if r_err else float("nan")
    return out


def joint_score(val: dict) -> float:
    """The validation figure ``best_joint.pt`` is chosen by: the product of depth abs-rel and the two
    pose RPEs (translation and rotation), so that a relative gain in any of the three counts the same
    (a checkpoint 10 % better in rotation and 10 % worse in depth ties). ``best.pt`` stays chosen by
    abs-rel alone."""
    return float(val["abs_rel"] * val["rpe_t_mm"] * val["rpe_r_rad"])


class WeightAverage:
    """An exponential moving average of a model's parameters and buffers (``--ema``)."""

    def __init__(self, net: torch.nn.Module, decay: float):
        import copy

        self.decay = decay
        self.model = copy.deepcopy(net)
        self.model.requires_grad_(False)

    @torch.no_grad()
    def update(self, net: torch.nn.Module) -> None:
        for avg, cur in zip(self.model.state_dict().values(), net.state_dict().values()):
            if avg.dtype.is_floating_point:
                avg.mul_(self.decay).add_(cur, alpha=1.0 - self.decay)
            else:
                avg.copy_(cur)


def save_atomic(obj, path: Path):
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", choices=sorted(M.PRESETS), default="edge")
    ap.add_argument("--variant", choices=["dsn", "single", "stack"], default="dsn")
    ap.add_argument("--data", type=Path, required=True, help="folder with train/ and val/ sequences")
    ap.add_argument("--out", type=Path, required=True, help="run folder (checkpoints, log)")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--minutes", type=float, default=0.0,
                    help="also stop after this much wall time of training and validation, summed over resumes (0 = no limit)")
    ap.add_argument("--batch", type=int, default=2, help="windows per step")
    ap.add_argument("--window", type=int, default=10)
    ap.add_argument("--res", choices=["crop", "full"], default="crop",
                    help="crop: random 96x128 crops of the 192x256 frames (same intrinsics); full: whole frames")
    ap.add_argument("--pose-from", choices=M.POSE_FROM, default="lstm", help="the pose head (model.POSE_FROM)")
    ap.add_argument("--lstm-levels", default=",".join(map(str, M.LSTM_LEVELS)),
                    help="the three encoder levels (0-based, 0 = 1/2) whose blocks are ConvLSTM cells")
    ap.add_argument("--depth-weight", type=float, default=1.0,
                    help="multiplies the paper's depth weights (500, 1000); 0 trains pose alone (a diagnostic)")
    ap.add_argument("--pose-weight", type=float, default=1.0, help="multiplies the paper's pose weights (500, 100)")
    ap.add_argument("--stride", default="1",
                    help="frame strides a training window is drawn at, e.g. 1,2,3 (one per window, uniformly); validation is at stride 1")
    ap.add_argument("--resume", action="store_true", help="require a checkpoint in --out and continue from it")
    ap.add_argument("--lr", type=float, default=2e-4)
    ap.add_argument("--decay-every", type=int, default=10000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-bf16", action="store_true", help="train in float32 (default: bfloat16 autocast)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ckpt-every-s", type=float, default=120.0)
    ap.add_argument("--val-every", type=int, default=50)
    ap.add_argument("--print-every", type=int, default=5)
    ap.add_argument("--ema", type=float, default=0.0, metavar="DECAY",
                    help="also keep and validate an exponential moving average of the weights (module docs); 0: off")
    ap.add_argument("--init", type=Path, help="start from these weights (a weights.pt), e.g. to fine-tune at full resolution")
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    bf16 = not args.no_bf16
    args.out.mkdir(parents=True, exist_ok=True)
    t_load = time.time()
    (in_size, in_k), half = M.input_geometry(args.preset), M.is_half(args.preset)
    train_seqs = D.load_split(args.data, "train", half)
    val_seqs = D.load_split(args.data, "val", half)
    print(f"data: {len(train_seqs)} training sequences ({sum(len(s.rgb) for s in train_seqs)} frames), "
          f"{len(val_seqs)} validation, {train_seqs[0].rgb.shape[1]}x{train_seqs[0].rgb.shape[2]}, "
          f"loaded in {time.time() - t_load:.1f} s", flush=True)
    for sq in train_seqs + val_seqs:
        assert sq.rgb.shape[1:3] == in_size, f"{sq.name}: {sq.rgb.shape[1:3]} frames, the model's size is {in_size}"
        assert np.allclose(sq.intrinsics, in_k, atol=1e-3), f"{sq.name}: intrinsics {sq.intrinsics} differ from the model's {in_k}"
    jumps = sum(len(sq.jumps) for sq in train_seqs)
    print(f"{jumps} jumps in the training sequences (state reset, no pose target there)", flush=True)

    torch.manual_seed(args.seed)
    net = make_model(args.preset, args.variant, args.pose_from, [int(v) for v in args.lstm_levels.split(",")])
    M.init_weights(net, args.seed)
    # Start the disparity head at the training set's median disparity (a faster start, same network).
    all_d = np.concatenate([s.depth[::10][s.depth[::10] > 0] for s in train_seqs])
    med = float(np.median(1.0 / all_d))
    p = min(max((med - M.DISP_B) / M.DISP_A, 1e-3), 1 - 1e-3)
    with torch.no_grad():
        net.disp.bias.fill_(math.log(p / (1 - p)))
    if args.init:
        net.load_state_dict(torch.load(args.init, map_location="cpu"))
        print(f"initialised from {args.init}", flush=True)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr, betas=(0.9, 0.999))
    rng = np.random.default_rng(args.seed)
    step = 0
    elapsed = 0.0
    ckpt_path = args.out / "ckpt.pt"
    best = {"abs_rel": float("inf")}
    best_joint = {}
    best_ema = {"abs_rel": float("inf")}
    best_joint_ema = {}
    ema = None
    if not 0.0 <= args.ema < 1.0:
        raise SystemExit(f"--ema {args.ema}: a decay in [0, 1)")
    if args.resume and not ckpt_path.exists():
        raise SystemExit(f"--resume: no checkpoint at {ckpt_path}")
    if ckpt_path.exists():
        ck = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        net.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        step, elapsed = ck["step"], ck["elapsed"]
        rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        best = ck.get("best", best)
        best_joint = ck.get("best_joint", best_joint)
        best_ema = ck.get("best_ema", best_ema)
        best_joint_ema = ck.get("best_joint_ema", best_joint_ema)
        print(f"resumed from {ckpt_path} at step {step} ({elapsed / 60:.1f} min trained)", flush=True)
    if args.ema > 0:
        ema = WeightAverage(net, args.ema)
        if ckpt_path.exists() and "ema" in ck:
            ema.model.load_state_dict(ck["ema"])
        else:
            print("weight average (--ema) starts from the current weights", flush=True)
    windows = Windows(train_seqs, args.window, args.variant, rng, CROP if args.res == "crop" else None,
                      [int(v) for v in args.stride.split(",")])
    log_path = args.out / "log.csv"
    fields = ["step", "elapsed_s", "lr", "loss", "disp", "grad", "rot", "trans", "val_abs_rel", "val_sc_inv",
              "val_rpe_t_mm", "val_rpe_r_rad"]
    if not log_path.exists():
        with open(log_path, "w", newline="") as f:
            csv.writer(f).writerow(fields)
    log_ema_path = args.out / "log_ema.csv"
    if ema is not None and not log_ema_path.exists():
        with open(log_ema_path, "w", newline="") as f:
            csv.writer(f).writerow(["step", "ema_decay", "val_abs_rel", "val_sc_inv", "val_rpe_t_mm", "val_rpe_r_rad"])
    params = sum(p.numel() for p in net.parameters())
    print(f"{args.preset} {args.variant}: {params} parameters, batch {args.batch} x {args.window} frames, "
          f"{'bf16 autocast' if bf16 else 'float32'}, {args.threads} thread(s)", flush=True)

    def checkpoint():
        save_atomic({"model": net.state_dict(), "opt": opt.state_dict(), "step": step, "elapsed": elapsed,
                     "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "args": vars(args),
                     "best": best, "best_joint": best_joint, "best_ema": best_ema, "best_joint_ema": best_joint_ema,
                     **({"ema": ema.model.state_dict()} if ema is not None else {})}, ckpt_path)
        save_atomic(net.state_dict(), args.out / "weights.pt")
        if ema is not None:
            save_atomic(ema.model.state_dict(), args.out / "ema.pt")

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    net.train()
    last_ckpt = time.time()
    acc = {k: 0.0 for k in ("loss", *WEIGHTS)}
    n_acc = 0
    while step < args.steps and (args.minutes <= 0 or elapsed < args.minutes * 60) and not stop:
        t0 = time.time()
        lr = args.lr * 0.9 ** (step // args.decay_every)
        for g in opt.param_groups:
            g["lr"] = lr
        img, gt_d, valid, gt_p, reset, has_pose = windows.sample(args.batch)
        d, p = run_window(net, args.variant, img, bf16, reset)
        terms = frame_losses(d.flatten(0, 1), p.flatten(0, 1), gt_d.flatten(0, 1), valid.flatten(0, 1), gt_p.flatten(0, 1),
                             has_pose.flatten(0, 1))
        terms["disp"] = terms["disp"] * args.depth_weight
        terms["grad"] = terms["grad"] * args.depth_weight
        terms["rot"] = terms["rot"] * args.pose_weight
        terms["trans"] = terms["trans"] * args.pose_weight
        loss = total_loss(terms)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if ema is not None:
            ema.update(net)
        step += 1
        acc["loss"] += float(loss.detach())
        for kk, v in terms.items():
            acc[kk] += float(v.detach()) * WEIGHTS[kk]
        n_acc += 1
        val = {}
        if step % args.val_every == 0 or step == args.steps:
            val = validate(net, args.variant, val_seqs, args.window, bf16)
            if val["abs_rel"] < best["abs_rel"]:
                best = {"abs_rel": val["abs_rel"], "step": step, **val}
                save_atomic(net.state_dict(), args.out / "best.pt")
            score = joint_score(val)
            if score < best_joint.get("score", float("inf")):
                best_joint = {"score": score, "step": step, **val}
                save_atomic(net.state_dict(), args.out / "best_joint.pt")
            if ema is not None:
                val_ema = validate(ema.model, args.variant, val_seqs, args.window, bf16)
                if val_ema["abs_rel"] < best_ema["abs_rel"]:
                    best_ema = {"abs_rel": val_ema["abs_rel"], "step": step, **val_ema}
                    save_atomic(ema.model.state_dict(), args.out / "best_ema.pt")
                score = joint_score(val_ema)
                if score < best_joint_ema.get("score", float("inf")):
                    best_joint_ema = {"score": score, "step": step, **val_ema}
                    save_atomic(ema.model.state_dict(), args.out / "best_joint_ema.pt")
                with open(log_ema_path, "a", newline="") as f:
                    csv.writer(f).writerow([step, args.ema, *(f"{val_ema[kk]:.5f}" for kk in ("abs_rel", "sc_inv", "rpe_t_mm", "rpe_r_rad"))])
                val["ema"] = val_ema
        # Wall time of the run, validation included (what --minutes limits and a resume adds to).
        elapsed += time.time() - t0
        if step % args.print_every == 0 or val:
            mean = {kk: v / n_acc for kk, v in acc.items()}
            sps = elapsed / step
            eta = (args.steps - step) * sps
            if args.minutes > 0:
                eta = min(eta, args.minutes * 60 - elapsed)
            msg = (f"step {step}/{args.steps} loss {mean['loss']:.3f} (disp {mean['disp']:.3f} grad {mean['grad']:.3f} "
                   f"rot {mean['rot']:.3f} trans {mean['trans']:.3f}) {sps:.2f} s/step, {elapsed / 60:.1f} min, "
                   f"eta {max(eta, 0) / 60:.1f} min")
            if val:
                msg += (f" | val abs-rel {val['abs_rel']:.4f} sc-inv {val['sc_inv']:.4f} "
                        f"RPE {val['rpe_t_mm']:.3f} mm {val['rpe_r_rad']:.4f} rad")
                if "ema" in val:
                    v = val["ema"]
                    msg += (f" | ema abs-rel {v['abs_rel']:.4f} sc-inv {v['sc_inv']:.4f} "
                            f"RPE {v['rpe_t_mm']:.3f} mm {v['rpe_r_rad']:.4f} rad")
            print(msg, flush=True)
            with open(log_path, "a", newline="") as f:
                csv.writer(f).writerow([step, f"{elapsed:.1f}", lr, *(f"{mean[kk]:.5f}" for kk in ("loss", *WEIGHTS)),
                                        *(f"{val.get(kk, float('nan')):.5f}" for kk in ("abs_rel", "sc_inv", "rpe_t_mm", "rpe_r_rad"))])
            acc = {kk: 0.0 for kk in acc}
            n_acc = 0
        if time.time() - last_ckpt > args.ckpt_every_s:
            checkpoint()
            last_ckpt = time.time()
    checkpoint()
    print(f"done: step {step}, {elapsed / 60:.1f} min; weights in {args.out / 'weights.pt'}", flush=True)


if __name__ == "__main__":
    main()
