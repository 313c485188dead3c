"""The paper's accuracy metrics in numpy (no torch): one definition, mirrored by runtime/src/metrics.rs.

Depth (DenseSLAMNet, Wang/Frahm/Pizer 2018, following Eigen et al. 2014), per image, over the pixels
where the true depth z* and the prediction z are finite and > 0 (a true depth of 0 = no measurement),
depth in mm, d_i = log10(z_i) - log10(z*_i):

  sc_inv       sqrt(mean(d^2) - mean(d)^2)                  unitless (log10)
  abs_rel      mean |z - z*| / z*                           unitless
  abs_inv      mean |1/z - 1/z*|                            1/m (depths converted from mm)
  sq_rel       mean (z - z*)^2 / z*                         mm
  rmse         sqrt(mean (z - z*)^2)                        mm
  rmse_log     sqrt(mean(d^2))                              unitless (log10)
  log10        mean |d|                                     unitless
  sc_inv_ln    sc_inv with ln instead of log10 (= ln(10) * sc_inv), for comparison with ln-based tables
  rmse_log_ln  rmse_log with ln instead of log10 (= ln(10) * rmse_log)

sc-inv per range of true depth (ScInvByRange): per image, d minus that image's own mean d over all of
its valid pixels; the centred d are pooled over all images per bin of true depth
(DEPTH_EDGES_MM: [0, 10), [10, 20), [20, 40), [40, 80), [80, inf) mm); the value of a bin is
sqrt(mean of its pooled squared centred d) (log10, unitless; None/NaN for an empty bin).

Pose, one sequence: true poses T_world_cam [N, 4, 4] (mm) and predicted relative motions
T_prev_cur [N, 6] (the network's rx, ry, rz rad with R = Rz @ Ry @ Rx, then tx, ty, tz mm) or
[N, 4, 4]; `no_target` bool [N], True where a frame has no pose target (a reset or cut before it;
frame 0 never has one):

  rpe_t_mm, rpe_r_deg  RPE: E_i = inv(G_i) @ P_i with G_i = inv(T_{i-1}) @ T_i, over the frames with
                       a target; RMS over them of |trans(E_i)| (mm) and of angle(E_i) (degrees,
                       angle = arccos((trace R - 1) / 2)). NaN without any such frame.
  ate_mm               ATE: the predictions are chained within each segment (a segment starts at
                       frame 0 and at every frame without a target, at the identity, as the
                       runtime's trajectory restarts), each segment's positions are aligned to the
                       true ones by the least-squares rotation + translation (no scale; Kabsch /
                       Horn), and ATE is the RMS over all frames of the residual position (mm).
  corr_rx/ry/rz        Pearson correlation over the frames with a target of predicted against true
                       rx, ry, rz (the Euler angles of P_i and G_i); NaN when fewer than two frames
                       or either side is constant.
  frames               frames with a target.

Baselines (pose_baselines): zero motion (the identity every frame) and the per-sequence mean step
(the oracle constant: every frame predicts the mean over the frames with a target of the true
6-vectors rx, ry, rz, tx, ty, tz).

    python reference/metrics.py --fixture tests/data/metrics_fixture.json   # write the parity fixture
    python reference/metrics.py --check tests/data/metrics_fixture.json     # regenerate and compare
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from data import euler_to_matrix, matrix_to_euler  # noqa: E402  (numpy only)

DEPTH_EDGES_MM = (0.0, 10.0, 20.0, 40.0, 80.0, math.inf)
DEPTH_KEYS = ("sc_inv", "abs_rel", "abs_inv", "sq_rel", "rmse", "rmse_log", "log10", "sc_inv_ln", "rmse_log_ln")
DEPTH_LABELS = {
    "sc_inv": "sc-inv",
    "abs_rel": "abs-rel",
    "abs_inv": "abs-inv 1/m",
    "sq_rel": "sq-rel mm",
    "rmse": "RMSE mm",
    "rmse_log": "RMSE-log",
    "log10": "log10",
    "sc_inv_ln": "sc-inv(ln)",
    "rmse_log_ln": "RMSE-log(ln)",
}
POSE_KEYS = ("rpe_t_mm", "rpe_r_deg", "ate_mm", "corr_rx", "corr_ry", "corr_rz")
POSE_LABELS = {
    "rpe_t_mm": "RPE t mm",
    "rpe_r_deg": "RPE r deg",
    "ate_mm": "ATE mm",
    "corr_rx": "corr rx",
    "corr_ry": "corr ry",
    "corr_rz": "corr rz",
}


# ----------------------------------------------------------------------------------------------- depth


def valid_pixels(pred_mm, true_mm, mask=None) -> np.ndarray:
    """bool: prediction and truth finite and > 0, and `mask` (if given) nonzero."""
    p = np.asarray(pred_mm, dtype=np.float64)
    t = np.asarray(true_mm, dtype=np.float64)
    if p.shape != t.shape:
        raise ValueError(f"prediction {p.shape} and truth {t.shape} differ in shape")
    with np.errstate(invalid="ignore"):
        m = np.isfinite(p) & np.isfinite(t) & (p > 0) & (t > 0)
    if mask is not None:
        m &= np.asarray(mask).astype(bool)
    return m


def depth_metrics(pred_mm, true_mm, mask=None) -> dict:
    """The depth metrics of one image (module docstring); NaN everywhere (count 0) without a valid pixel."""
    m = valid_pixels(pred_mm, true_mm, mask)
    p = np.asarray(pred_mm, dtype=np.float64)[m]
    t = np.asarray(true_mm, dtype=np.float64)[m]
    if p.size == 0:
        return {**{k: float("nan") for k in DEPTH_KEYS}, "count": 0}
    d = np.log10(p) - np.log10(t)
    dl = np.log(p) - np.log(t)
    e = p - t
    return {
        "sc_inv": float(np.sqrt(max(np.mean(d * d) - np.mean(d) ** 2, 0.0))),
        "abs_rel": float(np.mean(np.abs(e) / t)),
        "abs_inv": float(np.mean(np.abs(1.0 / p - 1.0 / t)) * 1000.0),
        "sq_rel": float(np.mean(e * e / t)),
        "rmse": float(np.sqrt(np.mean(e * e))),
        "rmse_log": float(np.sqrt(np.mean(d * d))),
        "log10": float(np.mean(np.abs(d))),
        "sc_inv_ln": float(np.sqrt(max(np.mean(dl * dl) - np.mean(dl) ** 2, 0.0))),
        "rmse_log_ln": float(np.sqrt(np.mean(dl * dl))),
        "count": int(p.size),
    }


def range_label(lo: float, hi: float) -> str:
    """'0-10', ..., '80-inf' (mm of true depth)."""
    f = lambda v: "inf" if math.isinf(v) else f"{v:g}"  # noqa: E731
    return f"{f(lo)}-{f(hi)}"


class ScInvByRange:
    """sc-inv per range of true depth, pooled over images (module docstring)."""

    def __init__(self, edges_mm=DEPTH_EDGES_MM):
        e = [float(v) for v in edges_mm]
        if len(e) < 2 or any(not (a < b) for a, b in zip(e, e[1:])):
            raise ValueError(f"bin edges must increase: {edges_mm}")
        self.edges = e
        self.sq = [0.0] * (len(e) - 1)
        self.n = [0] * (len(e) - 1)

    def add(self, pred_mm, true_mm, mask=None) -> None:
        """One image: d centred by the image's own mean over all its valid pixels, binned by true depth."""
        m = valid_pixels(pred_mm, true_mm, mask)
        p = np.asarray(pred_mm, dtype=np.float64)[m]
        t = np.asarray(true_mm, dtype=np.float64)[m]
        if p.size == 0:
            return
        d = np.log10(p) - np.log10(t)
        c = d - d.mean()
        for b, (lo, hi) in enumerate(zip(self.edges, self.edges[1:])):
            sel = (t >= lo) & (t < hi)
            self.sq[b] += float(np.sum(c[sel] ** 2))
            self.n[b] += int(np.count_nonzero(sel))

    def result(self) -> list[dict]:
        """[{lo_mm, hi_mm, sc_inv (None when empty), count}] per bin."""
        return [{"lo_mm": lo, "hi_mm": hi, "sc_inv": math.sqrt(s / n) if n else None, "count": n}
                for lo, hi, s, n in zip(self.edges, self.edges[1:], self.sq, self.n)]

    def by_label(self) -> dict:
        """{'0-10': value, ...}, NaN for an empty bin."""
        return {range_label(r["lo_mm"], r["hi_mm"]): (r["sc_inv"] if r["sc_inv"] is not None else float("nan"))
                for r in self.result()}


# ------------------------------------------------------------------------------------------------ pose


def rigid_inv(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform, [R^T, -R^T t] (as the runtime: no general inverse)."""
    out = np.eye(4)
    rt = t[:3, :3].T
    out[:3, :3] = rt
    out[:3, 3] = -(rt @ t[:3, 3])
    return out


def motion_to_matrix(m) -> np.ndarray:
    """4x4 of a 6-vector rx, ry, rz (rad, R = Rz @ Ry @ Rx), tx, ty, tz (mm)."""
    t = np.eye(4)
    t[:3, :3] = euler_to_matrix(np.asarray(m[:3], dtype=np.float64))
    t[:3, 3] = np.asarray(m[3:], dtype=np.float64)
    return t


def matrix_to_motion(t: np.ndarray) -> np.ndarray:
    """The 6-vector of a 4x4 (inverse of motion_to_matrix for |ry| < pi/2)."""
    return np.concatenate([matrix_to_euler(t[:3, :3]), t[:3, 3]])


def relative_poses(poses: np.ndarray) -> np.ndarray:
    """[N, 4, 4]: inv(T_{i-1}) @ T_i for i >= 1, the identity at 0."""
    poses = np.asarray(poses, dtype=np.float64)
    rel = np.repeat(np.eye(4)[None], len(poses), axis=0)
    for i in range(1, len(poses)):
        rel[i] = rigid_inv(poses[i - 1]) @ poses[i]
    return rel


def as_motion_matrices(pred_rel) -> np.ndarray:
    """[N, 4, 4] from [N, 6] motion vectors or [N, 4, 4] matrices."""
    a = np.asarray(pred_rel, dtype=np.float64)
    if a.ndim == 2 and a.shape[1] == 6:
        return np.stack([motion_to_matrix(v) for v in a]) if len(a) else np.zeros((0, 4, 4))
    if a.ndim == 3 and a.shape[1:] == (4, 4):
        return a
    raise ValueError(f"relative motions must be [N, 6] or [N, 4, 4], not {a.shape}")


def target_mask(n: int, no_target=None) -> np.ndarray:
    """bool [N], True where the frame has a pose target: not frame 0, not marked in `no_target`."""
    has = np.ones(n, dtype=bool)
    if no_target is not None:
        nt = np.asarray(no_target, dtype=bool)
        if nt.shape != (n,):
            raise ValueError(f"no_target has shape {nt.shape}, not ({n},)")
        has &= ~nt
    if n:
        has[0] = False
    return has


def rotation_angle(r: np.ndarray) -> float:
    """Angle of a rotation matrix, radians: arccos((trace - 1) / 2), clipped."""
    return float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


def align_rigid(a: np.ndarray, b: np.ndarray):
    """R, t minimising sum |R a + t - b|^2 (Kabsch/Umeyama without scale), a and b [N, 3]."""
    ma, mb = a.mean(0), b.mean(0)
    h = (a - ma).T @ (b - mb)
    u, _, vt = np.linalg.svd(h)
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T)) or 1.0])
    r = vt.T @ s @ u.T
    return r, mb - r @ ma


def pearson(x, y) -> float:
    """Pearson correlation; NaN for fewer than two values or a constant side."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.size < 2 or np.all(x == x[0]) or np.all(y == y[0]):
        return float("nan")
    cx, cy = x - x.mean(), y - y.mean()
    den = math.sqrt(float(np.sum(cx * cx)) * float(np.sum(cy * cy)))
    return float(np.sum(cx * cy) / den) if den > 0 else float("nan")


def rotation_angles(pred_rel, poses, no_target=None):
    """Predicted and true (rx, ry, rz) [M, 3] of the M frames with a pose target."""
    poses = np.asarray(poses, dtype=np.float64)
    pr = as_motion_matrices(pred_rel)
    gt = relative_poses(poses)
    has = target_mask(len(poses), no_target)
    idx = np.flatnonzero(has)
    pe = np.array([matrix_to_euler(pr[i][:3, :3]) for i in idx]).reshape(-1, 3)
    te = np.array([matrix_to_euler(gt[i][:3, :3]) for i in idx]).reshape(-1, 3)
    return pe, te


def pose_metrics(pred_rel, poses, no_target=None) -> dict:
    """RPE, ATE and per-axis rotation correlation of one sequence (module docstring)."""
    poses = np.asarray(poses, dtype=np.float64)
    n = len(poses)
    pr = as_motion_matrices(pred_rel)
    if len(pr) != n or n == 0:
        raise ValueError(f"{len(pr)} relative motions for {n} poses")
    gt = relative_poses(poses)
    has = target_mask(n, no_target)
    t_err, r_err = [], []
    for i in np.flatnonzero(has):
        e = rigid_inv(gt[i]) @ pr[i]
        t_err.append(float(np.linalg.norm(e[:3, 3])))
        r_err.append(math.degrees(rotation_angle(e[:3, :3])))
    # ATE: chained per segment from the identity, each segment aligned on its own.
    starts = [0] + [i for i in range(1, n) if not has[i]] + [n]
    sq, count = 0.0, 0
    for a, b in zip(starts, starts[1:]):
        cur = np.eye(4)
        est = [cur[:3, 3].copy()]
        for i in range(a + 1, b):
            cur = cur @ pr[i]
            est.append(cur[:3, 3].copy())
        est = np.stack(est)
        ref = poses[a:b, :3, 3]
        r, t = align_rigid(est, ref)
        sq += float(np.sum((est @ r.T + t - ref) ** 2))
        count += b - a
    pe, te = rotation_angles(pr, poses, no_target)
    nan = float("nan")
    return {
        "rpe_t_mm": math.sqrt(float(np.mean(np.square(t_err)))) if t_err else nan,
        "rpe_r_deg": math.sqrt(float(np.mean(np.square(r_err)))) if r_err else nan,
        "ate_mm": math.sqrt(sq / count),
        "corr_rx": pearson(pe[:, 0], te[:, 0]),
        "corr_ry": pearson(pe[:, 1], te[:, 1]),
        "corr_rz": pearson(pe[:, 2], te[:, 2]),
        "frames": int(has.sum()),
    }


def zero_motion(n: int) -> np.ndarray:
    """The zero-motion prediction: [N, 4, 4] identities."""
    return np.repeat(np.eye(4)[None], n, axis=0)


def mean_step(poses, no_target=None) -> np.ndarray:
    """The mean over the frames with a target of the true 6-vectors (rx, ry, rz, tx, ty, tz); zeros without any."""
    poses = np.asarray(poses, dtype=np.float64)
    gt = relative_poses(poses)
    idx = np.flatnonzero(target_mask(len(poses), no_target))
    if idx.size == 0:
        return np.zeros(6)
    return np.mean(np.stack([matrix_to_motion(gt[i]) for i in idx]), axis=0)


def mean_step_prediction(poses, no_target=None) -> np.ndarray:
    """The mean-step prediction: [N, 4, 4], motion_to_matrix(mean_step(...)) every frame."""
    step = motion_to_matrix(mean_step(poses, no_target))
    return np.repeat(step[None], len(poses), axis=0)


def baseline_predictions(poses, no_target=None) -> dict:
    """{'zero_motion': [N, 4, 4], 'mean_step': [N, 4, 4]}: the baselines' relative motions."""
    return {"zero_motion": zero_motion(len(poses)), "mean_step": mean_step_prediction(poses, no_target)}


def pose_baselines(poses, no_target=None) -> dict:
    """{'zero_motion': pose_metrics, 'mean_step': pose_metrics} of the two baselines of one sequence."""
    return {k: pose_metrics(v, poses, no_target) for k, v in baseline_predictions(poses, no_target).items()}


# --------------------------------------------------------------------------------------------- fixture

FIXTURE_SEED = 20180611
FIXTURE_TOL = 1e-9  # --check: relative (and absolute, near 0) tolerance on every float


def _f32(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _jsonable(v):
    """Floats as floats (repr, full precision), NaN and inf as None, arrays as nested lists."""
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def fixture() -> dict:
    """Seeded inputs (f32-exact values) and the results of every metric above on them."""
    rng = np.random.default_rng(FIXTURE_SEED)
    images = []
    for k, (h, w, scale) in enumerate([(6, 8, 1.0), (8, 10, 1.3), (7, 9, 0.75)]):
        yy, xx = np.mgrid[0:h, 0:w]
        # log10 depth from 2 to 200 mm: a slope across the image plus noise.
        lg = np.log10(2.0) + 2.0 * (xx + yy * 0.6) / (w - 1 + (h - 1) * 0.6)
        lg = np.clip(lg + rng.normal(0.0, 0.08, (h, w)), np.log10(2.0), np.log10(200.0))
        true = _f32(10.0 ** lg)
        true[rng.random((h, w)) < 0.15] = 0.0  # no measurement
        pred = _f32(true * scale * np.exp(rng.normal(0.0, 0.12, (h, w))))
        pred[true == 0] = _f32(rng.uniform(2.0, 200.0, int((true == 0).sum())))
        if k == 1:
            pred[0, 0] = np.nan  # not finite: skipped
            pred[1, 1] = 0.0  # not > 0: skipped
        images.append({"height": h, "width": w, "true_mm": true.ravel(), "pred_mm": pred.ravel()})
    per_image = [depth_metrics(im["pred_mm"], im["true_mm"]) for im in images]
    by_range = ScInvByRange()
    for im in images:
        by_range.add(im["pred_mm"], im["true_mm"])

    # A 20-frame trajectory with a cut before frame 12; the prediction is the truth with a scale error
    # on translation and noise, garbage at the frames without a target (they must not count).
    n, cut = 20, 12
    poses = [np.eye(4)]
    for i in range(1, n):
        m = np.concatenate([rng.normal(0.0, 0.03, 3), rng.normal([0.5, -0.3, 2.0], 1.0)])
        if i == cut:
            m = np.array([0.6, -0.4, 0.9, 40.0, -25.0, 60.0])
        poses.append(poses[-1] @ motion_to_matrix(m))
    poses = np.stack(poses)
    # f32-exact matrices, the values the runtime's f32 poses hold.
    poses = _f32(poses)
    no_target = np.zeros(n, dtype=bool)
    no_target[[0, cut]] = True
    gt_rel = relative_poses(poses)
    pred6 = []
    for i in range(n):
        m = matrix_to_motion(gt_rel[i])
        m = np.concatenate([m[:3] * 0.7 + rng.normal(0.0, 0.01, 3), m[3:] * 0.8 + rng.normal(0.0, 0.3, 3)])
        if no_target[i]:
            m = np.array([1.0, -1.0, 0.5, 100.0, 100.0, -100.0])
        pred6.append(m)
    pred = _f32(as_motion_matrices(np.array(pred6)))
    pred[:, 3] = [0.0, 0.0, 0.0, 1.0]

    out = {
        "generator": "python reference/metrics.py --fixture tests/data/metrics_fixture.json",
        "note": "inputs are float32-exact; results are float64 (repr); null = NaN / empty / inf",
        "seed": FIXTURE_SEED,
        "depth": {
            "images": images,
            "per_image": per_image,
            "mean": {k: float(np.mean([r[k] for r in per_image])) for k in DEPTH_KEYS},
            "range_edges_mm": list(DEPTH_EDGES_MM),
            "sc_inv_by_range": by_range.result(),
        },
        "pose": {
            "gt": poses,
            "pred_rel": pred,
            "no_target": no_target,
            "model": pose_metrics(pred, poses, no_target),
            "mean_step_motion": mean_step(poses, no_target),
            **pose_baselines(poses, no_target),
        },
    }
    return _jsonable(out)


def _diff(a, b, path="", out=None, tol=FIXTURE_TOL):
    out = [] if out is None else out
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            out.append(f"{path}: keys {sorted(set(a) ^ set(b))} differ")
        for k in sorted(set(a) & set(b)):
            _diff(a[k], b[k], f"{path}.{k}", out, tol)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: lengths {len(a)} and {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            _diff(x, y, f"{path}[{i}]", out, tol)
    elif isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
        if a != b or type(a) is not type(b):
            out.append(f"{path}: {a!r} != {b!r}")
    elif abs(a - b) > tol * max(abs(a), abs(b), 1e-3):
        out.append(f"{path}: {a!r} != {b!r}")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--fixture", type=Path, help="write the parity fixture (inputs and results) to FILE")
    g.add_argument("--check", type=Path, help="regenerate the fixture and compare with FILE (exit 1 on a difference)")
    args = ap.parse_args()
    fx = fixture()
    if args.fixture:
        args.fixture.parent.mkdir(parents=True, exist_ok=True)
        args.fixture.write_text(json.dumps(fx, indent=1, allow_nan=False) + "\n")
        print(f"wrote {args.fixture}")
        return 0
    committed = json.loads(args.check.read_text())
    diffs = _diff(fx, committed)
    if diffs:
        print(f"{args.check}: {len(diffs)} differences from the regenerated fixture (tolerance {FIXTURE_TOL:g}):")
        for d in diffs[:20]:
            print("  " + d)
        print(f"regenerate with: python reference/metrics.py --fixture {args.check}")
        return 1
    print(f"{args.check}: matches the regenerated fixture (tolerance {FIXTURE_TOL:g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
