"""Sequences for training and evaluation: dsn-sim, camera-board recordings, TUM RGB-D, 7-Scenes.

A dsn-sim sequence folder (``settings.txt`` and ``depth_scale.txt`` present; TUM RGB-D layout) holds
rgb/*.png (8-bit RGB), depth/*.png (16-bit, ``depth_scale.txt`` units per mm, 0 = no depth), rgb.txt /
depth.txt, groundtruth.txt (``t tx ty tz qx qy qz qw``, camera to world, mm) intrinsics.txt and
jumps.txt (frame indices before which the camera jumped: a cut, where the runtime resets the state; a
missing file means none). ``load_sequence`` reads one into arrays (cached beside it as a folder of .npy
files, whose rgb and depth it maps read-only: the pages are the operating system's file cache, shared
by every process that reads the same sequences, so two trainings on 300 sequences hold their 9 GB of
frames once, and a process holds only the frames it touches) and
optionally halves its resolution (2x2 means; a depth pixel is kept only where all four are valid;
evaluation only: training keeps the model's intrinsics, see train.py).

Other layouts (read by layouts.py, which states each one's units and conventions; ``load_sequence``
detects the layout):

* a camera-board recording (``recording.txt``): the network-view rgb, the true depth (gt_depth/,
  zeros where not recorded) and the true poses (groundtruth.txt, mm; a recording without them is
  refused), cuts at the trajectory's ``# reset`` marks;
* TUM RGB-D as published (rgb.txt + depth.txt, no settings.txt): rgb and depth associated as TUM's
  associate.py (0.02 s), depth at 5000 units per metre, groundtruth.txt in metres interpolated to the
  rgb times; frames without depth or a pose are dropped (a printed note counts them);
* 7-Scenes (frame-000000.pose.txt): colour, 16-bit mm depth, 4x4 poses in metres.

Their frames are mapped onto the model's size and intrinsics (model.INPUT_SIZE, model.INTRINSICS) as
the runtime does (crop and scale; RGB bilinear, depth nearest); a camera narrower than the model's view
is refused, so TUM and 7-Scenes at their published intrinsics need ``intrinsics=`` of a wider camera.
They are not cached. Bad input raises ``layouts.LayoutError`` naming the file and line; ``load_many``
reads every sequence under a folder and reports the bad ones instead of stopping.

Relative motion targets follow the model's pose output: rx, ry, rz (rad, R = Rz @ Ry @ Rx) and
tx, ty, tz (mm) of the current camera in the previous camera's frame,
T_prev_cur = inv(T_world_prev) @ T_world_cur; the first frame of a window has the identity.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

try:
    import layouts as L
except ImportError:  # imported as part of a package
    from . import layouts as L

LayoutError = L.LayoutError

CACHE_VERSION = 3
#: The arrays of a cache folder (one .npy each); rgb and depth are memory-mapped.
CACHE_FIELDS = ("rgb", "depth", "poses", "k", "jumps")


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


def _model_geometry() -> None:
    """Checks that layouts.py's copy of model.INPUT_SIZE and model.INTRINSICS is model.py's, without
    importing torch (model.py's literals are read from its source unless it is already imported)."""
    if getattr(_model_geometry, "done", False):
        return
    m = sys.modules.get("model")
    if m is not None and hasattr(m, "INPUT_SIZE") and hasattr(m, "INTRINSICS"):
        vals = {"INPUT_SIZE": tuple(m.INPUT_SIZE), "INTRINSICS": tuple(m.INTRINSICS)}
    else:
        vals = {}
        tree = ast.parse((Path(__file__).resolve().parent / "model.py").read_text())
        for node in tree.body:
            if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
                if node.targets[0].id in ("INPUT_SIZE", "INTRINSICS"):
                    vals[node.targets[0].id] = tuple(ast.literal_eval(node.value))
    want = {"INPUT_SIZE": tuple(L.MODEL_INPUT_SIZE), "INTRINSICS": tuple(L.MODEL_INTRINSICS)}
    assert vals == want, f"layouts.py's model geometry {want} differs from model.py's {vals}"
    _model_geometry.done = True


def load_sequence(folder: Path, half: bool = False, *, intrinsics=None, max_difference: float = L.MAX_DIFFERENCE_S,
                  note=print) -> Sequence:
    """One sequence folder of any layout (see the module docs). ``intrinsics`` (fx, fy, cx, cy) and
    ``max_difference`` (s, the rgb/depth association window) apply to the published layouts; ``note``
    receives the notes on dropped frames."""
    folder = Path(folder)
    # Only dsn-sim sequences are cached, so a cache means dsn-sim (read first, as always).
    cache = folder / f"cache_v{CACHE_VERSION}_{'half' if half else 'full'}"
    if intrinsics is None and all((cache / f"{f}.npy").exists() for f in CACHE_FIELDS):
        return _read_cache(folder.name, cache)
    layout = L.detect_layout(folder)
    if layout != "dsn-sim":
        _model_geometry()
        plan = L.plan_sequence(folder, layout, intrinsics=intrinsics, max_difference=max_difference)
        for line in plan.notes:
            note(line)
        fr = L.load_frames(plan, model=True)
        seq = Sequence(fr.name, fr.rgb, fr.depth, fr.poses, fr.intrinsics, fr.jumps)
        return halve(seq) if half else seq
    if intrinsics is not None:
        raise LayoutError(f"{folder}: a dsn-sim folder: its intrinsics.txt holds its intrinsics (no override)")
    old = folder / f"cache_v2_{'half' if half else 'full'}.npz"  # the same arrays in one .npz
    if old.exists():
        z = np.load(old)
        seq = Sequence(folder.name, z["rgb"], z["depth"], z["poses"], tuple(float(v) for v in z["k"]), z["jumps"])
    else:
        seq = _read_raw(folder)
        if half:
            seq = halve(seq)
    _write_cache(seq, cache)
    return _read_cache(folder.name, cache)


def _write_cache(seq: Sequence, cache: Path) -> None:
    """Writes a cache folder whole or not at all (a temporary folder renamed; a concurrent writer's
    finished folder wins)."""
    tmp = cache.with_name(cache.name + f".tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    arrays = {"rgb": seq.rgb, "depth": seq.depth, "poses": seq.poses, "k": np.array(seq.intrinsics), "jumps": seq.jumps}
    for name in CACHE_FIELDS:
        np.save(tmp / f"{name}.npy", np.ascontiguousarray(arrays[name]))
    try:
        os.replace(tmp, cache)
    except OSError:  # another process finished the same folder first
        shutil.rmtree(tmp, ignore_errors=True)


def _read_cache(name: str, cache: Path) -> Sequence:
    """A cached sequence: rgb and depth memory-mapped read-only, the small arrays read."""
    z = {f: np.load(cache / f"{f}.npy", mmap_mode="r" if f in ("rgb", "depth") else None) for f in CACHE_FIELDS}
    return Sequence(name, z["rgb"], z["depth"], z["poses"], tuple(float(v) for v in z["k"]), z["jumps"])


def load_split(root: Path, split: str, half: bool = False) -> list[Sequence]:
    folders = sorted((Path(root) / split).glob("seq*"), key=lambda p: int(p.name[3:]))
    assert folders, f"no sequences under {Path(root) / split}"
    return [load_sequence(f, half) for f in folders]


def _natural(p: Path):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", p.as_posix())]


def find_sequences(root: Path) -> list[Path]:
    """Every sequence folder under root (root itself if it is one), in natural order; a sequence
    folder's subfolders are not searched."""
    root = Path(root)
    if L.looks_like_sequence(root):
        return [root]
    found = []
    for dirpath, dirnames, _ in os.walk(root):
        d = Path(dirpath)
        if d != root and L.looks_like_sequence(d):
            found.append(d)
            dirnames[:] = []
            continue
        dirnames[:] = [n for n in dirnames if not n.startswith(".")]
    return sorted(found, key=_natural)


def load_many(root: Path, half: bool = False, note=print, **options) -> tuple[list[Sequence], list[tuple[Path, str]]]:
    """Every sequence under root (any layout): (the sequences read, [(folder, error message)] of those
    that could not be, each also passed to ``note``). A sequence's name is its path below root.
    ``options`` go to load_sequence (intrinsics, max_difference)."""
    root = Path(root)
    good, bad = [], []
    for folder in find_sequences(root):
        try:
            seq = load_sequence(folder, half, note=note, **options)
        except (ValueError, AssertionError, OSError) as e:  # LayoutError is a ValueError
            bad.append((folder, str(e)))
            note(f"skipped {folder}: {e}")
            continue
        if folder != root:
            seq.name = folder.relative_to(root).as_posix()
        good.append(seq)
    return good, bad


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
