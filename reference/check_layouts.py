"""Checks layouts.py and data.py's dispatch on small fixtures written in a temporary folder.

    python reference/check_layouts.py

numpy and pillow only (no torch). One line per check; the exit status is 1 if any fails.

Fixtures: a TUM RGB-D sequence as published (freiburg1 by its folder name, 640x480, unsynchronised
rgb and depth 5-15 ms apart, an rgb frame without depth and a depth frame without rgb, depth at 5000
units per metre, a 100 Hz ground truth in metres on other times than the frames, starting after the
first frame and with a gap of more than 0.1 s), a 7-Scenes sequence (a 65535 depth pixel, a JPEG
colour frame), a camera-board recording (cuts, frames without true depth or a true pose) and a
dsn-sim folder. Each is read back exactly (at the camera's own geometry), the poses against the
analytic trajectory the fixture was sampled from; then every kind of bad input, the field-of-view
refusal, and the mapping of a camera wider than the model onto the model's intrinsics.
"""

from __future__ import annotations

import math
import shutil
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
import data as D  # noqa: E402
import layouts as L  # noqa: E402

RESULTS: list[tuple[str, bool]] = []


def check(name):
    def run(fn):
        try:
            fn()
            RESULTS.append((name, True))
            print(f"ok    {name}", flush=True)
        except Exception as e:  # noqa: BLE001
            RESULTS.append((name, False))
            detail = traceback.format_exc().strip().splitlines()
            print(f"FAIL  {name}: {type(e).__name__}: {e}", flush=True)
            print("      " + "\n      ".join(detail[-6:]), flush=True)
        return fn

    return run


# --------------------------------------------------------------------------------------------------
# Writing fixtures

RNG = np.random.default_rng(7)
B = 1305031102.0  # a TUM-like epoch


def ts(t: float) -> tuple[str, float]:
    """A timestamp as written (6 decimals) and as read back."""
    s = f"{t:.6f}"
    return s, float(s)


def save_png16(path: Path, a: np.ndarray):
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(a.astype(np.uint16)).save(path, compress_level=1)


def save_rgb(path: Path, a: np.ndarray, **kw):
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(a.astype(np.uint8), "RGB").save(path, **kw)


def write_lines(path: Path, lines):
    path.write_text("".join(line + "\n" for line in lines))


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
Q0 = np.array([0.2, -0.1, 0.3, 0.9]) / np.linalg.norm([0.2, -0.1, 0.3, 0.9])
P0 = np.array([1.25, -0.4, 0.7])  # m
V = np.array([0.35, 0.12, -0.21])  # m/s
OMEGA = 1.3  # rad/s


def analytic(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and quaternion of a screw motion that linear + slerp interpolation reproduces."""
    a = OMEGA * (t - B)
    q = qmul(Q0, np.concatenate([AXIS * math.sin(a / 2), [math.cos(a / 2)]]))
    return P0 + V * (t - B), q


def analytic_pose_mm(t: float) -> np.ndarray:
    p, q = analytic(t)
    m = np.eye(4)
    m[:3, :3] = L.quat_to_matrix(q)
    m[:3, 3] = p * 1000.0
    return m


def make_tum(folder: Path, n: int = 10, size=(640, 480), intrinsics_txt=None):
    """A TUM sequence: returns the expectations (rgb times read back, depth offsets, kept indices ...)."""
    w, h = size
    folder.mkdir(parents=True)
    rgb_rows, depth_rows, exp = [], [], {"rgb": {}, "depth": {}, "rgb_t": [], "depth_t": {}}
    offsets = [0.005, -0.008, 0.012, None, -0.015, 0.007, -0.010, 0.014, 0.006, -0.011]
    for k in range(n):
        s, t = ts(B + k / 30.0 + 0.0003 * ((k * 7) % 3))
        exp["rgb_t"].append(t)
        img = RNG.integers(0, 256, (h, w, 3), dtype=np.uint8)
        save_rgb(folder / "rgb" / f"{s}.png", img, compress_level=1)
        rgb_rows.append(f"{s} rgb/{s}.png")
        exp["rgb"][k] = img
        o = offsets[k % len(offsets)]
        if o is None:  # no depth frame near this rgb frame
            continue
        ds, dt = ts(t + o)
        raw = RNG.integers(1000, 20000, (h, w)).astype(np.uint16)
        raw[RNG.random((h, w)) < 0.05] = 0
        save_png16(folder / "depth" / f"{ds}.png", raw)
        depth_rows.append((dt, f"{ds} depth/{ds}.png"))
        exp["depth"][k] = raw
        exp["depth_t"][k] = dt
    # A depth frame between rgb 8 and 9, within 0.02 s of both, but each has a closer one.
    if n >= 10:
        ds, dt = ts(0.5 * (exp["rgb_t"][8] + exp["rgb_t"][9]))
        save_png16(folder / "depth" / f"{ds}.png", np.full((h, w), 4321, np.uint16))
        depth_rows.append((dt, f"{ds} depth/{ds}.png"))
        exp["extra_depth_t"] = dt
    depth_rows.sort()
    write_lines(folder / "rgb.txt", ["# color images", "# file: 'fixture.bag'", "# timestamp filename"] + rgb_rows)
    write_lines(folder / "depth.txt", ["# depth maps", "# file: 'fixture.bag'", "# timestamp filename"]
                + [r for _, r in depth_rows])
    # Ground truth at 100 Hz on other times: from just after rgb 0 to past the last frame, with a gap
    # of more than 0.1 s around rgb 6.
    gt = ["# ground truth trajectory", "# file: 'fixture.bag'", "# timestamp tx ty tz qx qy qz qw"]
    gap_c = exp["rgb_t"][6] if n > 6 else None
    gt_t = []
    for j in range(int((n / 30.0 + 0.2) * 100)):
        s, t = ts(B + 0.0137 + 0.01 * j)
        if gap_c is not None and abs(t - gap_c) < 0.056:
            continue
        p, q = analytic(t)
        gt.append(f"{s} " + " ".join(f"{v:.12f}" for v in p) + " " + " ".join(f"{v:.12f}" for v in q))
        gt_t.append(t)
    write_lines(folder / "groundtruth.txt", gt)
    exp["gt_t"] = np.array(gt_t)
    if intrinsics_txt is not None:
        write_lines(folder / "intrinsics.txt", ["# width height fx fy cx cy", intrinsics_txt])
    return exp


def associate_py(first, second, max_difference):
    """TUM's associate.py (offset 0), verbatim in logic."""
    first_keys, second_keys = list(first), list(second)
    potential = [(abs(a - b), a, b) for a in first_keys for b in second_keys if abs(a - b) < max_difference]
    potential.sort()
    matches = []
    for _, a, b in potential:
        if a in first_keys and b in second_keys:
            first_keys.remove(a)
            second_keys.remove(b)
            matches.append((a, b))
    matches.sort()
    return matches


def rigid(rng) -> np.ndarray:
    q = rng.normal(size=4)
    m = np.eye(4)
    m[:3, :3] = L.quat_to_matrix(q / np.linalg.norm(q))
    m[:3, 3] = rng.normal(size=3)
    return m


def write_4x4(path: Path, m: np.ndarray):
    write_lines(path, [" ".join(f"{v:.12e}" for v in row) for row in m])


def make_7scenes(folder: Path, n: int = 5, size=(640, 480), jpeg_at: int = 2):
    w, h = size
    folder.mkdir(parents=True)
    rng = np.random.default_rng(11)
    exp = {"rgb": [], "depth": [], "poses": []}
    for i in range(n):
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        if i == jpeg_at:
            # Smooth, so the JPEG stays close to it.
            yy, xx = np.mgrid[0:h, 0:w]
            img = np.stack([(xx * 255 // w), (yy * 255 // h), ((xx + yy) * 127 // (w + h))], -1).astype(np.uint8)
            save_rgb(folder / f"frame-{i:06d}.color.jpg", img, quality=95)
        else:
            save_rgb(folder / f"frame-{i:06d}.color.png", img, compress_level=1)
        raw = rng.integers(300, 4000, (h, w)).astype(np.uint16)
        raw[0, 0] = 65535
        raw[1, 2] = 0
        raw[rng.random((h, w)) < 0.01] = 65535
        save_png16(folder / f"frame-{i:06d}.depth.png", raw)
        m = rigid(rng)
        write_4x4(folder / f"frame-{i:06d}.pose.txt", m)
        exp["rgb"].append(img)
        exp["depth"].append(raw)
        exp["poses"].append(m)
    return exp


def make_recording(folder: Path, n: int = 8, k=(128.0, 128.0, 127.5, 95.5), size=(256, 192),
                   no_pose=(6,), no_gt_depth=(2,), resets=(0, 3, 6), groundtruth=True):
    w, h = size
    folder.mkdir(parents=True)
    for sub in ("rgb", "depth", "gt_depth"):
        (folder / sub).mkdir()
    rng = np.random.default_rng(5)
    rows = {x: [] for x in ("rgb", "depth", "gt_depth", "traj", "gt")}
    exp = {"rgb": [], "gt_depth": [], "pred_depth": [], "poses": [], "pred_poses": [], "t": []}
    for i in range(n):
        s, t = ts(12.5 + i / 30.0)
        exp["t"].append(t)
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        save_rgb(folder / "rgb" / f"{s}.png", img, compress_level=1)
        rows["rgb"].append(f"{s} rgb/{s}.png")
        pred = rng.integers(0, 65535, (h, w)).astype(np.uint16)
        save_png16(folder / "depth" / f"{s}.png", pred)
        rows["depth"].append(f"{s} depth/{s}.png")
        gd = rng.integers(0, 30000, (h, w)).astype(np.uint16)
        if i not in no_gt_depth:
            save_png16(folder / "gt_depth" / f"{s}.png", gd)
            rows["gt_depth"].append(f"{s} gt_depth/{s}.png")
        if i in resets:
            rows["traj"].append("# reset")
        pp = rigid(rng)
        pp[:3, 3] *= 50
        qp = quat_of(pp[:3, :3])
        rows["traj"].append(f"{s} " + " ".join(f"{v:.6f}" for v in pp[:3, 3]) + " " + " ".join(f"{v:.9f}" for v in qp))
        gp = rigid(rng)
        gp[:3, 3] *= 50
        qg = quat_of(gp[:3, :3])
        if i not in no_pose:
            rows["gt"].append(f"{s} " + " ".join(f"{v:.6f}" for v in gp[:3, 3]) + " " + " ".join(f"{v:.9f}" for v in qg))
        exp["rgb"].append(img)
        exp["pred_depth"].append(pred)
        exp["gt_depth"].append(None if i in no_gt_depth else gd)
        exp["poses"].append(tum_pose(gp[:3, 3], qg))
        exp["pred_poses"].append(tum_pose(pp[:3, 3], qp))
    write_lines(folder / "rgb.txt", ["# network-view frames", "# timestamp filename"] + rows["rgb"])
    write_lines(folder / "depth.txt", ["# predicted depth", "# timestamp filename"] + rows["depth"])
    write_lines(folder / "gt_depth.txt", ["# true depth on the network view's grid", "# timestamp filename"]
                + rows["gt_depth"])
    write_lines(folder / "trajectory.txt", ["# predicted trajectory (camera-to-world, millimetres); `# reset` "
                                            "starts a segment", "# timestamp tx ty tz qx qy qz qw"] + rows["traj"])
    if groundtruth:
        write_lines(folder / "groundtruth.txt", ["# ground truth trajectory (camera-to-world, millimetres)",
                                                 "# timestamp tx ty tz qx qy qz qw"] + rows["gt"])
    write_lines(folder / "intrinsics.txt", ["# width height fx fy cx cy", f"{w} {h} " + " ".join(repr(v) for v in k)])
    write_lines(folder / "depth_scale.txt", ["# depth PNG units per millimetre", "100"])
    write_lines(folder / "recording.txt", ["# a dsn-board recording", "format = 1", "complete = true"])
    return exp


def quat_of(r: np.ndarray) -> np.ndarray:
    w = math.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    if w > 1e-3:
        q = np.array([(r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w), w])
    else:  # fine for the fixtures' random rotations: retry via the largest diagonal
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1 + r[i, i] - r[j, j] - r[k, k]) * 2
        q = np.zeros(4)
        q[i] = s / 4
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    return q / np.linalg.norm(q)


def tum_pose(t, q) -> np.ndarray:
    """The 4x4 of a pose as written (6 and 9 decimals) and read back."""
    t = [float(f"{v:.6f}") for v in t]
    q = np.array([float(f"{v:.9f}") for v in q])
    m = np.eye(4)
    m[:3, :3] = L.quat_to_matrix(q / np.linalg.norm(q))
    m[:3, 3] = t
    return m


def make_dsn_sim(folder: Path, n: int = 6, size=(256, 192)):
    w, h = size
    folder.mkdir(parents=True)
    rng = np.random.default_rng(3)
    rows = {x: [] for x in ("rgb", "depth", "gt")}
    exp = {"rgb": [], "depth": [], "poses": []}
    for i in range(n):
        s, _ = ts(i / 30.0)
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        raw = rng.integers(0, 15000, (h, w)).astype(np.uint16)
        save_rgb(folder / "rgb" / f"{s}.png", img, compress_level=1)
        save_png16(folder / "depth" / f"{s}.png", raw)
        m = rigid(rng)
        m[:3, 3] *= 20
        q = quat_of(m[:3, :3])
        rows["rgb"].append(f"{s} rgb/{s}.png")
        rows["depth"].append(f"{s} depth/{s}.png")
        rows["gt"].append(f"{s} " + " ".join(f"{v:.6f}" for v in m[:3, 3]) + " " + " ".join(f"{v:.9f}" for v in q))
        exp["rgb"].append(img)
        exp["depth"].append(raw.astype(np.float32) / 100.0)
        # As _read_raw reads it: the quaternion as written, not renormalised.
        pose = np.eye(4)
        pose[:3, :3] = D.quat_to_matrix([float(f"{v:.9f}") for v in q])
        pose[:3, 3] = [float(f"{v:.6f}") for v in m[:3, 3]]
        exp["poses"].append(pose)
    write_lines(folder / "rgb.txt", ["# color images", "# timestamp filename"] + rows["rgb"])
    write_lines(folder / "depth.txt", ["# depth maps", "# timestamp filename"] + rows["depth"])
    write_lines(folder / "groundtruth.txt", ["# ground truth trajectory (camera-to-world, millimetres)",
                                             "# timestamp tx ty tz qx qy qz qw"] + rows["gt"])
    write_lines(folder / "intrinsics.txt", ["# width height fx fy cx cy", f"{w} {h} 128.00000000000003 "
                                            "128.00000000000003 127.5 95.5"])
    write_lines(folder / "depth_scale.txt", ["# depth/*.png: 16-bit grey, value = depth in mm * 100", "100"])
    write_lines(folder / "settings.txt", ["# dsn-sim settings", "format = 1", f"frames = {n}"])
    write_lines(folder / "jumps.txt", ["# frames before which the camera jumped", "2", "5"])
    return exp


# --------------------------------------------------------------------------------------------------

TMP = Path(tempfile.mkdtemp(prefix="check_layouts_"))
TUM = TMP / "rgbd_dataset_freiburg1_fixture"
SEVEN = TMP / "7scenes" / "chess" / "seq-01"
REC = TMP / "recording"
SIM = TMP / "dsn" / "seq12"
tum_exp = make_tum(TUM)
seven_exp = make_7scenes(SEVEN)
rec_exp = make_recording(REC)
sim_exp = make_dsn_sim(SIM)
WIDE = (230.0, 228.5, 321.3, 238.7)  # a 640x480 camera wider than the model (108 x 93 degrees)


def raises(fn, *parts):
    """fn() must raise LayoutError whose message holds every part; returns the message."""
    try:
        fn()
    except L.LayoutError as e:
        msg = str(e)
        missing = [p for p in parts if p not in msg]
        assert not missing, f"message lacks {missing}: {msg}"
        return msg
    raise AssertionError(f"no LayoutError (expected one naming {parts})")


@check("layouts are detected (dsn-sim, recording, tum, 7scenes)")
def _():
    got = [L.detect_layout(p) for p in (SIM, REC, TUM, SEVEN)]
    assert got == ["dsn-sim", "recording", "tum", "7scenes"], got


@check("layouts.py's model geometry is model.py's (read without torch)")
def _():
    D._model_geometry()
    assert "torch" not in sys.modules


@check("association is TUM associate.py's (greedy by difference, one-to-one, ties by time)")
def _():
    assert L.associate([0.0, 0.010], [0.012], 0.02) == [(1, 0)]  # the closer rgb frame wins
    assert L.associate([0.0, 0.02], [0.01], 0.02) == [(0, 0)]  # a tie goes to the earlier rgb frame
    assert L.associate([0.0], [0.02], 0.02) == []  # strictly less than max_difference
    rng = np.random.default_rng(1)
    for trial in range(200):
        a = np.unique(np.round(rng.uniform(0, 2, rng.integers(1, 40)), 3))
        b = np.unique(np.round(rng.uniform(0, 2, rng.integers(1, 40)), 3))
        md = float(rng.choice([0.01, 0.02, 0.05]))
        want = associate_py(a.tolist(), b.tolist(), md)
        got = [(a[i], b[j]) for i, j in L.associate(a, b, md)]
        assert got == want, (trial, got, want)


@check("tum: associations, unmatched frames and frames without a pose dropped")
def _():
    plan = L.plan_sequence(TUM)
    rgb_t = tum_exp["rgb_t"]
    gt_t = tum_exp["gt_t"]
    # Independent expectation: a pose where the bracketing ground-truth samples are <= 0.1 s apart.
    def has_pose(t):
        lo = gt_t[gt_t <= t]
        hi = gt_t[gt_t >= t]
        return len(lo) and len(hi) and hi[0] - lo[-1] <= 0.1
    matched = [k for k in range(len(rgb_t)) if k in tum_exp["depth"]]
    kept = [k for k in matched if has_pose(rgb_t[k])]
    assert 3 not in matched and 0 not in kept and 6 not in kept and {1, 2, 4, 9} <= set(kept), kept
    assert np.array_equal(plan.timestamps, [rgb_t[k] for k in kept])
    want_depth = [f"{tum_exp['depth_t'][k]:.6f}.png" for k in kept]
    assert [d.path.name for d in plan.depth] == want_depth
    assert f"{tum_exp['extra_depth_t']:.6f}.png" not in [d.path.name for d in plan.depth]
    note = plan.notes[0]
    n_nopose = len(matched) - len(kept)
    assert (f"{len(kept)} of 10 rgb frames kept" in note and "dropped 1 without a depth frame" in note
            and f"{n_nopose} without a ground-truth pose" in note and "1 depth frames unmatched" in note), note
    assert plan.intrinsics == L.TUM_INTRINSICS["freiburg1"] and plan.size == (640, 480)


@check("tum: rgb and depth read back exactly (depth = value / 5 mm, 0 invalid)")
def _():
    fr = L.read_sequence(TUM, model=False)
    kept = [tum_exp["rgb_t"].index(t) for t in fr.timestamps]
    for i, k in enumerate(kept):
        assert np.array_equal(fr.rgb[i], tum_exp["rgb"][k])
        raw = tum_exp["depth"][k]
        assert np.array_equal(fr.depth[i], raw.astype(np.float32) / np.float32(5.0))
        assert np.array_equal(fr.depth[i] == 0, raw == 0)
    assert fr.depth.dtype == np.float32 and fr.intrinsics == L.TUM_INTRINSICS["freiburg1"]


@check("tum: poses interpolated (linear + slerp) match the analytic trajectory to 1e-6, in mm")
def _():
    fr = L.read_sequence(TUM, model=False)
    err = max(float(np.max(np.abs(p - analytic_pose_mm(t)))) for p, t in zip(fr.poses, fr.timestamps))
    assert err < 1e-6, err
    # The rgb times are not ground-truth times: the poses really are interpolated.
    assert not set(fr.timestamps) & set(tum_exp["gt_t"])


@check("tum: a camera narrower than the model is refused, naming both fields of view in degrees")
def _():
    fx, fy, cx, cy = L.TUM_INTRINSICS["freiburg1"]
    cam = math.degrees(math.atan((cx + 0.5) / fx) + math.atan((640 - 0.5 - cx) / fx))
    model = math.degrees(2 * math.atan(128 / 128))
    msg = raises(lambda: D.load_sequence(TUM, note=lambda _: None), f"{cam:.1f}", f"{model:.1f}", "freiburg1",
                 "degrees")
    assert f"{cam:.1f}" == "63.5" and "90.0" in msg, msg


@check("tum: with wider intrinsics, data.load_sequence maps onto the model and prints the note")
def _():
    notes = []
    s = D.load_sequence(TUM, intrinsics=WIDE, note=notes.append)
    assert s.rgb.shape[1:] == (192, 256, 3) and s.depth.shape[1:] == (192, 256), s.rgb.shape
    assert s.intrinsics == (128.0, 128.0, 127.5, 95.5) and len(s.jumps) == 0
    assert notes and "dropped" in notes[0], notes
    assert not list(TUM.glob("*.npz")), "published layouts are not cached"
    h = D.load_sequence(TUM, half=True, intrinsics=WIDE, note=notes.append)
    assert h.rgb.shape[1:] == (96, 128, 3)


@check("7scenes: colour (PNG and JPEG), depth (0 and 65535 invalid) and poses (m -> mm) read back")
def _():
    plan = L.plan_sequence(SEVEN)
    assert plan.intrinsics == (585.0, 585.0, 320.0, 240.0) and plan.size == (640, 480)
    assert plan.rgb[2].path.name == "frame-000002.color.jpg"
    fr = L.load_frames(plan, model=False)
    assert len(fr.rgb) == 5 and np.allclose(fr.timestamps, np.arange(5) / 30.0)
    for i in range(5):
        if i == 2:
            decoded = np.asarray(Image.open(SEVEN / "frame-000002.color.jpg").convert("RGB"))
            assert np.array_equal(fr.rgb[i], decoded)
            assert np.mean(np.abs(fr.rgb[i].astype(int) - seven_exp["rgb"][i])) < 3
        else:
            assert np.array_equal(fr.rgb[i], seven_exp["rgb"][i])
        raw = seven_exp["depth"][i]
        want = np.where(raw == 65535, 0, raw).astype(np.float32)
        assert np.array_equal(fr.depth[i], want) and fr.depth[i][0, 0] == 0 and fr.depth[i][1, 2] == 0
        m = seven_exp["poses"][i].copy()
        m[:3, 3] *= 1000
        assert np.max(np.abs(fr.poses[i] - m)) < 1e-6
    assert len(fr.jumps) == 0


@check("7scenes: published intrinsics refused (57.4 < 90.0 degrees)")
def _():
    cam = math.degrees(math.atan(320.5 / 585) + math.atan(319.5 / 585))
    raises(lambda: D.load_sequence(SEVEN), f"{cam:.1f}", "90.0", "7-Scenes")


@check("mapping a camera wider than the model: pixels follow u = cx + (u' - cx') fx / fx'")
def _():
    fx, fy, cx, cy = WIDE
    mfx, mfy, mcx, mcy = L.MODEL_INTRINSICS
    fr = L.read_sequence(SEVEN, model=True, intrinsics=WIDE)
    assert fr.rgb.shape == (5, 192, 256, 3) and fr.intrinsics == L.MODEL_INTRINSICS
    src_rgb = seven_exp["rgb"][0].astype(np.float64)
    raw = seven_exp["depth"][0]
    src_depth = np.where(raw == 65535, 0, raw).astype(np.float32)
    checked = 0
    for up, vp in [(0, 0), (255, 191), (127, 95), (31, 170), (200, 13), (90, 140), (17, 64), (240, 100)]:
        u = cx + (up - mcx) * fx / mfx
        v = cy + (vp - mcy) * fy / mfy
        # RGB: bilinear at (u, v), within one level (Q11 weights, as the runtime).
        u0, v0 = int(math.floor(u)), int(math.floor(v))
        a, b = u - u0, v - v0
        want = ((1 - a) * (1 - b) * src_rgb[v0, u0] + a * (1 - b) * src_rgb[v0, u0 + 1]
                + (1 - a) * b * src_rgb[v0 + 1, u0] + a * b * src_rgb[v0 + 1, u0 + 1])
        assert np.max(np.abs(fr.rgb[0][vp, up] - want)) <= 1.0, (up, vp, fr.rgb[0][vp, up], want)
        # Depth: the nearest source pixel, exactly (the check pixels are not near a half).
        if abs((u % 1) - 0.5) > 0.01 and abs((v % 1) - 0.5) > 0.01:
            assert fr.depth[0][vp, up] == src_depth[int(round(v)), int(round(u))], (up, vp)
            checked += 1
    assert checked >= 6, checked
    # No depth is blended: every mapped value is a source value.
    assert np.isin(fr.depth[0], src_depth).all()
    # The mapping's corners lie inside the frame, and its centre is the camera's principal point.
    m = L.crop_resize(WIDE, (640, 480))
    su, sv = m.source_of(mcx, mcy)
    assert abs(su - cx) < 1e-3 and abs(sv - cy) < 1e-3, (su, sv)


@check("mapping numbers and refusals as runtime/src/resize.rs's tests")
def _():
    m = L.crop_resize((400.0, 400.0, 319.5, 239.5), (640, 480), (200.0, 200.0, 127.5, 95.5))
    left, top = (x + 0.5 for x in m.source_of(-0.5, -0.5))
    assert abs(left - 64) < 1e-3 and abs(top - 48) < 1e-3, (left, top)
    su, sv = m.source_of(127.5, 95.5)
    assert abs(su - 319.5) < 1e-3 and abs(sv - 239.5) < 1e-3
    raises(lambda: L.crop_resize((400.0, 400.0, 159.5, 119.5), (320, 240), (100.0, 100.0, 127.5, 95.5)), "degrees")
    raises(lambda: L.crop_resize((200.0, 200.0, 600.0, 239.5), (640, 480), (200.0, 200.0, 127.5, 95.5)),
           "horizontally")
    raises(lambda: L.crop_resize((float("nan"), 1.0, 0.0, 0.0), (640, 480)), "not finite")
    # The model's exact view at twice its resolution touches the frame's edges: accepted, a 2x2 mean.
    m = L.crop_resize((256.0, 256.0, 255.5, 191.5), (512, 384))
    img = RNG.integers(0, 256, (384, 512, 3), dtype=np.uint8)
    got = m.rgb(img).astype(int)
    want = img.astype(int).reshape(192, 2, 256, 2, 3).sum(axis=(1, 3))
    assert np.array_equal(got, (want * 512 + (1 << 10)) >> 11), "2x2 mean, rounded half up"


@check("mapping at the model's own size and intrinsics is the identity")
def _():
    m = L.crop_resize(L.MODEL_INTRINSICS, (256, 192))
    assert m.identity
    img = RNG.integers(0, 256, (192, 256, 3), dtype=np.uint8)
    assert np.array_equal(m.rgb(img), img)


@check("recording: rgb, true depth (zeros where absent), true poses, cuts at `# reset`")
def _():
    notes = []
    s = D.load_sequence(REC, note=notes.append)
    kept = [0, 1, 2, 3, 4, 5, 7]  # frame 6 has no true pose
    assert len(s.rgb) == len(kept)
    for i, k in enumerate(kept):
        assert np.array_equal(s.rgb[i], rec_exp["rgb"][k])
        gd = rec_exp["gt_depth"][k]
        want = np.zeros((192, 256), np.float32) if gd is None else gd.astype(np.float32) / 100.0
        assert np.array_equal(s.depth[i], want)
        assert np.max(np.abs(s.poses[i] - rec_exp["poses"][k])) < 1e-9
    # Resets before frames 0, 3 and 6; frame 6 is dropped, so its cut lands on frame 7 (index 6).
    assert s.jumps.tolist() == [3, 6], s.jumps
    assert s.intrinsics == (128.0, 128.0, 127.5, 95.5)
    assert any("dropped 1 rgb frames without a pose" in n for n in notes), notes
    assert any("without true depth" in n for n in notes), notes


@check("recording: the predictions (depth, trajectory, segment starts) read back")
def _():
    p = L.read_recording_predictions(REC)
    for i in range(8):
        assert np.array_equal(p.depth[i], rec_exp["pred_depth"][i].astype(np.float32) / 100.0)
        assert np.max(np.abs(p.poses[i] - rec_exp["pred_poses"][i])) < 1e-9
    assert np.flatnonzero(p.segment_start).tolist() == [0, 3, 6]


@check("recording: without ground truth it is refused for training/evaluation")
def _():
    bad = TMP / "rec_nogt"
    make_recording(bad, groundtruth=False)
    raises(lambda: D.load_sequence(bad), "groundtruth.txt", "missing", "ground-truth poses")
    write_lines(bad / "groundtruth.txt", ["# ground truth trajectory", "# timestamp tx ty tz qx qy qz qw"])
    raises(lambda: D.load_sequence(bad), "groundtruth.txt:1:", "no poses")


@check("dsn-sim: load_sequence unchanged (same arrays as _read_raw, the same cache, rgb and depth memory-mapped)")
def _():
    s = D.load_sequence(SIM)
    assert (SIM / f"cache_v{D.CACHE_VERSION}_full" / "depth.npy").exists()
    assert isinstance(s.rgb, np.memmap) and isinstance(s.depth, np.memmap) and not s.depth.flags.writeable
    for i in range(len(sim_exp["rgb"])):
        assert np.array_equal(s.rgb[i], sim_exp["rgb"][i]) and np.array_equal(s.depth[i], sim_exp["depth"][i])
        assert np.array_equal(s.poses[i], sim_exp["poses"][i])
    assert s.jumps.tolist() == [2, 5] and s.intrinsics == (128.00000000000003, 128.00000000000003, 127.5, 95.5)
    raw = D._read_raw(SIM)
    again = D.load_sequence(SIM)  # from the cache
    for x in (raw, again):
        assert np.array_equal(x.rgb, s.rgb) and np.array_equal(x.depth, s.depth) and np.array_equal(x.poses, s.poses)
        assert np.array_equal(x.jumps, s.jumps) and x.intrinsics == s.intrinsics
    h = D.load_sequence(SIM, half=True)
    assert h.rgb.shape == (6, 96, 128, 3) and (SIM / f"cache_v{D.CACHE_VERSION}_half" / "rgb.npy").exists()


# --------------------------------------------------------------------------------------------------
# Bad input: a small TUM sequence (64x48, intrinsics.txt of a wide camera) edited one way at a time.

MINI = TMP / "mini_src"
make_tum(MINI, n=4, size=(64, 48), intrinsics_txt="64 48 30 30 31.5 23.5")
_count = [0]


def mini(edit=None, src=MINI) -> Path:
    _count[0] += 1
    d = TMP / f"bad{_count[0]:02d}_{src.name}"
    shutil.copytree(src, d)
    if edit:
        edit(d)
    return d


def lines_of(p: Path) -> list[str]:
    return p.read_text().splitlines()


def set_line(p: Path, n: int, text: str):
    ls = lines_of(p)
    ls[n - 1] = text
    write_lines(p, ls)


def field(p: Path, n: int, i: int) -> str:
    return lines_of(p)[n - 1].split()[i]


def read(folder):
    return lambda: L.read_sequence(folder, model=False)


@check("the small TUM fixture reads (rgb.txt lines 4-7, depth.txt 4-6; frames 1 and 2 kept)")
def _():
    fr = L.read_sequence(MINI, model=False)
    assert fr.rgb.shape == (2, 48, 64, 3), fr.rgb.shape
    s = D.load_sequence(MINI, note=lambda _: None)
    assert s.rgb.shape == (2, 192, 256, 3)


@check("bad: a list naming a missing file")
def _():
    d = mini(lambda d: set_line(d / "rgb.txt", 5, f"{field(d / 'rgb.txt', 5, 0)} rgb/nowhere.png"))
    raises(read(d), "rgb.txt:5:", "rgb/nowhere.png", "no such file")


@check("bad: unsorted timestamps")
def _():
    def edit(d):
        ls = lines_of(d / "rgb.txt")
        ls[4], ls[5] = ls[5], ls[4]
        write_lines(d / "rgb.txt", ls)
    raises(read(mini(edit)), "rgb.txt:6:", "sorted")


@check("bad: duplicate timestamps")
def _():
    def edit(d):
        p = d / "depth.txt"
        set_line(p, 5, f"{field(p, 4, 0)} {field(p, 5, 1)}")
    raises(read(mini(edit)), "depth.txt:5:", "duplicate")


@check("bad: non-numeric fields (a timestamp, a pose field) and a short pose line")
def _():
    raises(read(mini(lambda d: set_line(d / "rgb.txt", 6, f"12x.5 {field(d / 'rgb.txt', 6, 1)}"))),
           "rgb.txt:6:", "'12x.5'", "not a number")

    def edit(d):
        f = lines_of(d / "groundtruth.txt")[9].split()
        f[5] = "zero"
        set_line(d / "groundtruth.txt", 10, " ".join(f))
    raises(read(mini(edit)), "groundtruth.txt:10:", "'zero'")
    raises(read(mini(lambda d: set_line(d / "groundtruth.txt", 7, " ".join(lines_of(d / "groundtruth.txt")[6].split()[:7])))),
           "groundtruth.txt:7:", "7 field(s)")
    raises(read(mini(lambda d: set_line(d / "intrinsics.txt", 2, "64 48 30 f 31.5 23.5"))), "intrinsics.txt:2:", "'f'")


@check("bad: a depth PNG of the wrong bit depth, and of the wrong size")
def _():
    def eight_bit(d):
        name = field(d / "depth.txt", 5, 1)
        Image.fromarray(np.full((48, 64), 7, np.uint8)).save(d / name)
    msg = raises(read(mini(eight_bit)), "depth.txt:5:", "8-bit", "16-bit greyscale")
    assert "depth/" in msg

    def small(d):
        save_png16(d / field(d / "depth.txt", 6, 1), np.ones((24, 32), np.uint16))
    raises(read(mini(small)), "depth.txt:6:", "32x24", "64x48")


@check("bad: a pose with NaN, and a non-unit quaternion")
def _():
    def nan(d):
        f = lines_of(d / "groundtruth.txt")[11].split()
        f[2] = "nan"
        set_line(d / "groundtruth.txt", 12, " ".join(f))
    raises(read(mini(nan)), "groundtruth.txt:12:", "NaN")

    def scaled(d):
        f = lines_of(d / "groundtruth.txt")[7].split()
        f[4:8] = [f"{float(x) * 1.01:.9f}" for x in f[4:8]]
        set_line(d / "groundtruth.txt", 8, " ".join(f))
    raises(read(mini(scaled)), "groundtruth.txt:8:", "norm 1.01")


@check("bad: a truncated image (PNG in a list, JPEG in 7-Scenes)")
def _():
    def cut(d):
        p = d / field(d / "rgb.txt", 6, 1)
        p.write_bytes(p.read_bytes()[: 200])
    msg = raises(read(mini(cut)), "rgb.txt:6:", "truncated")
    assert ".png" in msg
    seven = TMP / "seven_small"
    make_7scenes(seven, n=3, size=(64, 48))
    jpg = seven / "frame-000002.color.jpg"
    jpg.write_bytes(jpg.read_bytes()[:300])
    raises(lambda: L.read_sequence(seven, model=False, intrinsics=(20, 20, 31.5, 23.5)),
           "frame-000002.color.jpg", "truncated")


@check("bad: no usable association; no pose for any frame")
def _():
    def shift(d):
        ls = lines_of(d / "depth.txt")
        for n in range(3, len(ls)):
            t, name = ls[n].split()
            ls[n] = f"{float(t) + 0.5:.6f} {name}"
        write_lines(d / "depth.txt", ls)
    raises(read(mini(shift)), "rgb.txt:4:", "no usable association")

    def late(d):
        ls = lines_of(d / "groundtruth.txt")
        ls = ls[:3] + [f"{float(x.split()[0]) + 100:.6f} " + " ".join(x.split()[1:]) for x in ls[3:]]
        write_lines(d / "groundtruth.txt", ls)
    raises(read(mini(late)), "groundtruth.txt:1:", "no usable association")


@check("bad: empty lists")
def _():
    raises(read(mini(lambda d: write_lines(d / "rgb.txt", ["# color images", "# timestamp filename"]))),
           "rgb.txt:1:", "no rgb frames listed")
    raises(read(mini(lambda d: write_lines(d / "groundtruth.txt", ["# nothing"]))), "groundtruth.txt:1:", "no poses")
    raises(read(mini(lambda d: (d / "depth.txt").write_text(""))), "depth.txt:1:", "no depth frames")


@check("bad: a non-rigid 4x4, a wrong last row, a NaN, a gap in 7-Scenes numbering")
def _():
    seven = TMP / "seven_bad_src"
    make_7scenes(seven, n=3, size=(64, 48), jpeg_at=-1)
    k = (20, 20, 31.5, 23.5)

    def copy(edit):
        _count[0] += 1
        d = TMP / f"bad{_count[0]:02d}_7"
        shutil.copytree(seven, d)
        edit(d)
        return lambda: L.read_sequence(d, model=False, intrinsics=k)

    def stretch(d):
        p = d / "frame-000001.pose.txt"
        m = np.array([[float(x) for x in line.split()] for line in lines_of(p)])
        m[1, :3] *= 1.05
        write_4x4(p, m)
    raises(copy(stretch), "frame-000001.pose.txt:2:", "not a rigid transform")
    raises(copy(lambda d: set_line(d / "frame-000002.pose.txt", 4, "0 0 0.5 1")), "frame-000002.pose.txt:4:", "last row")
    raises(copy(lambda d: set_line(d / "frame-000000.pose.txt", 3, "nan 0 0 0")), "frame-000000.pose.txt:3:", "NaN")

    def gap(d):
        for ext in ("pose.txt", "color.png", "depth.png"):
            (d / f"frame-000001.{ext}").unlink()
    raises(copy(gap), "frame-000001.pose.txt", "contiguously")
    raises(copy(lambda d: (d / "frame-000002.depth.png").unlink()), "frame-000002.depth.png", "missing")


@check("bad: recording lists off the rgb timestamps; unreadable text; unknown intrinsics; unknown layout")
def _():
    rec = TMP / "rec_bad"
    make_recording(rec)
    set_line(rec / "trajectory.txt", 4, "12.400000 0 0 0 0 0 0 1")
    raises(lambda: D.load_sequence(rec), "trajectory.txt:4:", "not in rgb.txt")
    raises(read(mini(lambda d: (d / "depth.txt").write_bytes(b"# depth\n1.0 depth/\xff.png\n"))), "depth.txt:2:", "UTF-8")
    nok = TMP / "tum_no_intrinsics"
    shutil.copytree(MINI, nok)
    (nok / "intrinsics.txt").unlink()
    raises(lambda: L.plan_sequence(nok), "no intrinsics", "freiburg1")
    empty = TMP / "just_a_folder"
    empty.mkdir()
    raises(lambda: L.detect_layout(empty), "not a sequence folder")
    half = mini(lambda d: (d / "depth.txt").unlink())
    raises(lambda: L.detect_layout(half), "depth.txt", "missing")


@check("load_many: reads the good sequences, reports the bad ones and goes on")
def _():
    root = TMP / "many"
    root.mkdir()
    make_dsn_sim(root / "a" / "seq1")
    make_recording(root / "b" / "rec")
    make_7scenes(root / "c" / "seq-01", n=2)  # published intrinsics: refused (field of view)
    bad = root / "d" / "broken"
    shutil.copytree(MINI, bad)
    (bad / field(bad / "rgb.txt", 5, 1)).write_bytes(b"\x89PNG\r\n\x1a\nnonsense")
    notes = []
    good, errors = D.load_many(root, note=notes.append)
    assert [s.name for s in good] == ["a/seq1", "b/rec"], [s.name for s in good]
    assert [p.relative_to(root).as_posix() for p, _ in errors] == ["c/seq-01", "d/broken"], errors
    assert "degrees" in errors[0][1] and "rgb.txt:5:" in errors[1][1], errors
    assert sum(n.startswith("skipped") for n in notes) == 2


@check("no torch imported")
def _():
    assert "torch" not in sys.modules


shutil.rmtree(TMP, ignore_errors=True)
failed = [n for n, ok in RESULTS if not ok]
print(f"{len(RESULTS)} checks, {len(failed)} failed" + (f": {', '.join(failed)}" if failed else ""))
sys.exit(1 if failed else 0)
