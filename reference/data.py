"""dsn-sim sequences (TUM RGB-D layout) for training and evaluation.

A sequence folder holds rgb/*.png (8-bit RGB), depth/*.png (16-bit, ``depth_scale.txt`` units per mm,
0 = no depth), rgb.txt / depth.txt, groundtruth.txt (``t tx ty tz qx qy qz qw``, camera to world, mm)
intrinsics.txt and jumps.txt (frame indices before which the camera jumped: a cut, where the runtime
resets the state; a missing file means none). ``load_sequence`` reads one into arrays (cached beside
it as a .npz) and optionally halves its resolution (2x2 means; a depth pixel is kept only where all
four are valid; evaluation only: training keeps the model's intrinsics, see train.py).

Relative motion targets follow the model's pose output: rx, ry, rz (rad, R = Rz @ Ry @ Rx) and
tx, ty, tz (mm) of the current camera in the previous camera's frame,
T_prev_cur = inv(T_world_prev) @ T_world_cur; the first frame of a window has the identity.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CACHE_VERSION = 2


@dataclass
class Sequence:
    name: str
    rgb: np.ndarray  # uint8 [N, H, W, 3]
    depth: np.ndarray  # float32 mm [N, H, W], 0 = invalid
    poses: np.ndarray  # float64 [N, 4, 4], camera to world
    intrinsics: tuple[float, float, float, float]  # fx, fy, cx, cy at this size
    jumps: np.ndarray = None  # int64 frame indices where the camera jumped (a cut before that frame)

    def __post_init__(self):
        if self.jumps is None:
            self.jumps = np.zeros(0, dtype=np.int64)

    def cut_mask(self) -> np.ndarray:
        """bool [N]: True where the state is reset before the frame (frame 0 and every jump)."""
        m = np.zeros(len(self.rgb), dtype=bool)
        m[0] = True
        m[self.jumps[self.jumps < len(m)]] = True
        return m


def quat_to_matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_euler(r: np.ndarray) -> np.ndarray:
    """rx, ry, rz with R = Rz @ Ry @ Rx."""
    ry = -np.arcsin(np.clip(r[2, 0], -1.0, 1.0))
    rx = np.arctan2(r[2, 1], r[2, 2])
    rz = np.arctan2(r[1, 0], r[0, 0])
    return np.array([rx, ry, rz])


def euler_to_matrix(e) -> np.ndarray:
    rx, ry, rz = e
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    rmx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rmy = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rmz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rmz @ rmy @ rmx


def relative_motion(t_world_prev: np.ndarray, t_world_cur: np.ndarray) -> np.ndarray:
    """The 6-vector (rx, ry, rz, tx, ty, tz) of T_prev_cur = inv(T_world_prev) @ T_world_cur."""
    rel = np.linalg.inv(t_world_prev) @ t_world_cur
    return np.concatenate([matrix_to_euler(rel[:3, :3]), rel[:3, 3]])


def _read_list(path: Path) -> list[list[str]]:
    rows = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            rows.append(line.split())
    return rows


def _read_raw(folder: Path) -> Sequence:
    from PIL import Image

    scale = float(_read_list(folder / "depth_scale.txt")[0][0])
    w, h, fx, fy, cx, cy = (float(v) for v in _read_list(folder / "intrinsics.txt")[0])
    rgb_rows = _read_list(folder / "rgb.txt")
    depth_rows = _read_list(folder / "depth.txt")
    gt_rows = _read_list(folder / "groundtruth.txt")
    assert len(rgb_rows) == len(depth_rows) == len(gt_rows), f"{folder}: list lengths differ"
    rgb = np.stack([np.asarray(Image.open(folder / r[1]).convert("RGB")) for r in rgb_rows])
    depth = np.stack([np.asarray(Image.open(folder / r[1]), dtype=np.uint16) for r in depth_rows])
    depth = depth.astype(np.float32) / scale
    poses = []
    for row in gt_rows:
        v = [float(x) for x in row[1:]]
        t = np.eye(4)
        t[:3, :3] = quat_to_matrix(v[3:7])
        t[:3, 3] = v[:3]
        poses.append(t)
    assert rgb.shape[1:3] == (int(h), int(w)), f"{folder}: image size differs from intrinsics.txt"
    jumps = np.zeros(0, dtype=np.int64)
    if (folder / "jumps.txt").exists():
        jumps = np.array([int(r[0]) for r in _read_list(folder / "jumps.txt")], dtype=np.int64)
        assert np.all((jumps > 0) & (jumps < len(rgb_rows))), f"{folder}/jumps.txt: frame index out of range"
    return Sequence(folder.name, rgb, depth, np.stack(poses), (fx, fy, cx, cy), jumps)


def halve(seq: Sequence) -> Sequence:
    """2x2 means of RGB; depth mean where all four pixels are valid, else 0. Intrinsics follow the
    OpenCV pixel-centre convention: f / 2, (c + 0.5) / 2 - 0.5."""
    n, h, w, _ = seq.rgb.shape
    rgb = seq.rgb.reshape(n, h // 2, 2, w // 2, 2, 3).astype(np.float32).mean(axis=(2, 4))
    d = seq.depth.reshape(n, h // 2, 2, w // 2, 2)
    valid = (d > 0).all(axis=(2, 4))
    depth = np.where(valid, d.mean(axis=(2, 4)), 0.0).astype(np.float32)
    fx, fy, cx, cy = seq.intrinsics
    k = (fx / 2, fy / 2, (cx + 0.5) / 2 - 0.5, (cy + 0.5) / 2 - 0.5)
    return Sequence(seq.name, np.round(rgb).astype(np.uint8), depth, seq.poses, k, seq.jumps)


def load_sequence(folder: Path, half: bool = False) -> Sequence:
    folder = Path(folder)
    cache = folder / f"cache_v{CACHE_VERSION}_{'half' if half else 'full'}.npz"
    if cache.exists():
        z = np.load(cache)
        return Sequence(folder.name, z["rgb"], z["depth"], z["poses"], tuple(float(v) for v in z["k"]), z["jumps"])
    seq = _read_raw(folder)
    if half:
        seq = halve(seq)
    tmp = cache.with_name(cache.stem + f".tmp{os.getpid()}.npz")
    np.savez(tmp, rgb=seq.rgb, depth=seq.depth, poses=seq.poses, k=np.array(seq.intrinsics), jumps=seq.jumps)
    os.replace(tmp, cache)
    return seq


def load_split(root: Path, split: str, half: bool = False) -> list[Sequence]:
    folders = sorted((Path(root) / split).glob("seq*"), key=lambda p: int(p.name[3:]))
    assert folders, f"no sequences under {Path(root) / split}"
    return [load_sequence(f, half) for f in folders]


def window_motions(poses: np.ndarray, start: int, length: int) -> np.ndarray:
    """[length, 6] targets for frames start .. start+length-1; the first is the identity."""
    out = np.zeros((length, 6))
    for t in range(1, length):
        out[t] = relative_motion(poses[start + t - 1], poses[start + t])
    return out


def stacked(rgb: np.ndarray, index: int, frames: int = 10) -> np.ndarray:
    """CNN-STACK input for frame ``index``: frames index, index-1, ..., index-frames+1 (clamped at 0),
    RGB of each, as uint8 [H, W, 3 * frames] (current frame first)."""
    idx = [max(index - k, 0) for k in range(frames)]
    return np.concatenate([rgb[i] for i in idx], axis=-1)
