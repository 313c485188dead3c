"""Published RGB-D sequence layouts, read for training and evaluation (numpy and pillow only).

``detect_layout(folder)`` names a folder's layout; ``plan_sequence`` parses and checks its lists and
poses (cheap: no image is decoded); ``load_frames`` decodes the frames, at the camera's own geometry
or mapped onto the model's. ``data.load_sequence`` dispatches here for every layout but dsn-sim.

Conventions shared by every layout: camera-to-world poses as 4x4 float64 with the translation in
millimetres; OpenCV camera axes (x right, y down, z forward) and pixel centres at integer
coordinates; depth is z in the camera frame in millimetres as float32, 0 = invalid.

Layouts, detected in this order (a folder matching none, or two, is refused):

1. **dsn-sim** (``settings.txt`` and ``depth_scale.txt``): what sim/ writes (see sim/src/io.rs):
   depth PNGs at ``depth_scale.txt`` units per mm (100), ``groundtruth.txt`` in mm, ``jumps.txt``.
   Read by ``data._read_raw`` exactly as before (not here).
2. **recording** (``recording.txt``): what the camera board records (board/src/record.rs):
   ``rgb/`` + ``rgb.txt`` the network-view frames, ``depth/`` + ``depth.txt`` the PREDICTED depth,
   ``trajectory.txt`` the PREDICTED poses (``t tx ty tz qx qy qz qw``, camera-to-world, mm, a
   ``# reset`` line before the first pose of each segment), ``intrinsics.txt``
   (``width height fx fy cx cy`` of the network view), ``depth_scale.txt`` (depth PNG units per mm,
   100), optional ``groundtruth.txt`` (true poses, mm, the rgb timestamps) and ``gt_depth/`` +
   ``gt_depth.txt`` (true depth, same scale). Timestamps are seconds with 6 decimals, strictly
   increasing, and match across the lists to the microsecond. As a training/evaluation sequence:
   rgb from rgb.txt, depth from gt_depth (zeros for frames it does not list), poses from
   groundtruth.txt, jumps at the frames after each ``# reset``. A recording without ground-truth
   poses (no groundtruth.txt, or one with no pose: a live camera) is refused; rgb frames that
   groundtruth.txt does not list are dropped (a note counts them). ``read_recording_predictions``
   reads what the board predicted.
3. **TUM RGB-D as published** (``rgb.txt`` and ``depth.txt``, no ``settings.txt``): lists
   ``timestamp filename``; rgb and depth frames are associated as TUM's associate.py does: every
   pair with ``|t_rgb - t_depth| < max_difference`` (0.02 s), taken greedily by increasing
   difference (ties by the rgb then the depth time), each frame at most once; unmatched frames are
   dropped (a note counts them). Depth PNGs are 16-bit at 5000 units per metre (5 per mm), 0 =
   invalid. ``groundtruth.txt`` is in METRES (``timestamp tx ty tz qx qy qz qw``, camera-to-world),
   interpolated to each rgb time (linear translation, slerp rotation) between the bracketing
   samples when they lie at most ``max_pose_gap`` (0.1 s) apart; frames without a pose are dropped
   (counted in the note). Intrinsics: the ``intrinsics`` argument, else ``intrinsics.txt``
   (``width height fx fy cx cy``), else by folder name: freiburg1 517.3 516.5 318.6 255.3,
   freiburg2 520.9 521.0 325.1 249.7, freiburg3 535.4 539.2 320.1 247.6 (at 640x480; lens
   distortion, which freiburg1 and 2 have, is not modelled, as in the runtime). TUM's depth is
   registered to the colour camera.
4. **7-Scenes** (``frame-000000.pose.txt``): ``frame-NNNNNN.color.png`` (or ``.color.jpg``),
   ``.depth.png`` (16-bit mm, 0 and 65535 invalid) and ``.pose.txt`` (4x4 camera-to-world, metres),
   numbered contiguously from 0. Intrinsics: the argument, else ``intrinsics.txt``, else 585 585 320
   240 at 640x480. No timestamps are published (``timestamps`` holds frame index / 30 s). The
   published depth comes from the depth camera and is not registered to the colour frames: take that
   into account before using it as a per-pixel target.

TUM and 7-Scenes sequences have no jumps (frames dropped for want of depth or a pose just make a
longer step between the frames kept).

Mapping onto the model (``load_frames(plan, model=True)``): a frame whose size or intrinsics are not
the model's (``MODEL_INPUT_SIZE``, ``MODEL_INTRINSICS``, equal to model.py's: data.py checks) is
brought onto them as the Rust runtime does (runtime/src/resize.rs): model pixel u' samples the camera
at ``u = cx + (u' - cx') * fx / fx'`` (likewise v), an axis-aligned crop and scale, computed from the
intrinsics rounded to f32 and held in Q16.16, positions clamped to the frame. RGB is bilinear with
Q11 weights and one rounding, the same bytes the runtime feeds the model; depth takes the nearest
source pixel (the Q16.16 position rounded, halves up) so no depths are blended across edges and
invalid pixels stay invalid. Poses are unchanged (same camera centre and axes). A camera whose field
of view does not cover the model's (the model's footprint leaves the frame by more than 1e-3 px) is
refused with both fields of view in degrees, the runtime's policy: nothing is invented past the
frame's edges. TUM and 7-Scenes at their published intrinsics are narrower than the model's 90
degree view and are refused unless other intrinsics are given.

Bad input raises ``LayoutError`` (a ``ValueError``) whose message starts ``FILE:LINE:`` (1-based)
where a line is at fault (``FILE:`` alone for a whole file or image without a list line): a listed
file that does not exist, unsorted or duplicate timestamps, a non-numeric or missing field, a depth
PNG not 16-bit greyscale or not at the frame size, a pose with NaN or inf, a quaternion whose norm
is off 1 by more than 1e-3, a 4x4 that is not rigid, a truncated or undecodable image, no usable
association, an empty list.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: The model's input size (rows, columns) and pinhole intrinsics (fx, fy, cx, cy) at that size; the
#: values of model.INPUT_SIZE and model.INTRINSICS (data.py asserts they agree, without torch).
MODEL_INPUT_SIZE = (192, 256)
MODEL_INTRINSICS = (128.0, 128.0, 127.5, 95.5)

#: associate.py's default: rgb and depth frames further apart than this (s) are not paired.
MAX_DIFFERENCE_S = 0.02
#: Ground-truth samples bracketing an rgb time may be at most this far apart (s).
MAX_POSE_GAP_S = 0.1
#: TUM depth PNG units per millimetre (5000 per metre).
TUM_DEPTH_UNITS_PER_MM = 5.0
#: TUM's published colour intrinsics (fx, fy, cx, cy) at 640x480, by camera.
TUM_INTRINSICS = {
    "freiburg1": (517.3, 516.5, 318.6, 255.3),
    "freiburg2": (520.9, 521.0, 325.1, 249.7),
    "freiburg3": (535.4, 539.2, 320.1, 247.6),
}
TUM_SIZE = (640, 480)
#: 7-Scenes' published intrinsics at 640x480.
SEVEN_SCENES_INTRINSICS = (585.0, 585.0, 320.0, 240.0)
SEVEN_SCENES_SIZE = (640, 480)
SEVEN_SCENES_FPS = 30.0
#: Tolerances: quaternion norm, rotation orthonormality, a 4x4's last row.
QUAT_NORM_TOL = 1e-3
ROTATION_TOL = 1e-3
LAST_ROW_TOL = 1e-6
#: Slack of the coverage test, pixels (runtime/src/resize.rs COVER_EPS).
COVER_EPS = 1e-3

LAYOUTS = ("dsn-sim", "recording", "tum", "7scenes")

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_Q = 16
_ONE = 1 << _Q
_WBITS = 11
_WONE = 1 << _WBITS


class LayoutError(ValueError):
    """A sequence folder that cannot be read as its layout; the message names the file and line."""


def _err(path, line, msg) -> LayoutError:
    return LayoutError(f"{path}:{line}: {msg}" if line is not None else f"{path}: {msg}")


# --------------------------------------------------------------------------------------------------
# Detection


def _has_7scenes_frames(folder: Path) -> bool:
    return any(folder.glob("frame-*.pose.txt")) or any(folder.glob("frame-*.color.*"))


def detect_layout(folder) -> str:
    """One of LAYOUTS, or LayoutError naming what the folder lacks or holds twice."""
    folder = Path(folder)
    if not folder.is_dir():
        raise _err(folder, None, "not a folder")
    has = lambda name: (folder / name).is_file()  # noqa: E731
    found = []
    if has("settings.txt") and has("depth_scale.txt"):
        found.append("dsn-sim")
    if has("recording.txt"):
        found.append("recording")
    if has("rgb.txt") and has("depth.txt") and not has("settings.txt") and not has("recording.txt"):
        found.append("tum")
    if has("frame-000000.pose.txt"):
        found.append("7scenes")
    if len(found) > 1:
        raise _err(folder, None, f"matches several layouts ({', '.join(found)}): cannot tell which to read")
    if found == ["tum"] and has("depth_scale.txt"):
        raise _err(folder / "depth_scale.txt", None,
                   "present without settings.txt: a dsn-sim folder missing its settings.txt? (a TUM folder "
                   "as published has no depth_scale.txt; TUM depth is 5000 units per metre)")
    if found:
        return found[0]
    if has("settings.txt"):
        raise _err(folder / "depth_scale.txt", None, "missing (settings.txt says dsn-sim, which needs it)")
    if has("rgb.txt") or has("depth.txt"):
        missing = "depth.txt" if has("rgb.txt") else "rgb.txt"
        raise _err(folder / missing, None, "missing (a TUM folder needs both rgb.txt and depth.txt)")
    if _has_7scenes_frames(folder):
        raise _err(folder / "frame-000000.pose.txt", None, "missing (7-Scenes frames are numbered from 0)")
    raise _err(folder, None, "not a sequence folder: none of settings.txt + depth_scale.txt (dsn-sim), "
               "recording.txt, rgb.txt + depth.txt (TUM), frame-000000.pose.txt (7-Scenes)")


def looks_like_sequence(folder: Path) -> bool:
    """Whether the folder holds any layout's marker (so that a failure to read it is worth reporting)."""
    names = ("settings.txt", "depth_scale.txt", "recording.txt", "rgb.txt", "depth.txt", "groundtruth.txt")
    return any((folder / n).is_file() for n in names) or _has_7scenes_frames(folder)


# --------------------------------------------------------------------------------------------------
# Text lists

_RESET = object()


def _read_lines(path: Path) -> list[str]:
    if not path.is_file():
        raise _err(path, None, "missing")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise _err(path, raw[: e.start].count(b"\n") + 1, "not UTF-8 text") from None
    return text.splitlines()


def _rows(path: Path, resets: bool = False) -> list[tuple[int, list[str]]]:
    """(1-based line, fields) of every line that is neither blank nor a comment; with ``resets``, a
    ``# reset`` comment gives (line, _RESET). Fields split on whitespace and commas (as associate.py)."""
    out = []
    for n, line in enumerate(_read_lines(path), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if resets and s[1:].split()[:1] == ["reset"]:
                out.append((n, _RESET))
            continue
        out.append((n, s.replace(",", " ").split()))
    return out


def _number(path, line, text, what) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _err(path, line, f"{what} {text!r} is not a number") from None
    return v


def _finite(path, line, text, what) -> float:
    v = _number(path, line, text, what)
    if not math.isfinite(v):
        raise _err(path, line, f"{what} is {text} (NaN or inf)")
    return v


def _nonempty(path: Path, rows, what: str):
    if not [r for r in rows if r[1] is not _RESET]:
        raise _err(path, 1, f"no {what} listed (only blank or comment lines)")


def _check_increasing(path: Path, lines: list[int], times: list[float]):
    for k in range(1, len(times)):
        if times[k] == times[k - 1]:
            raise _err(path, lines[k], f"duplicate timestamp {times[k]!r} (also line {lines[k - 1]})")
        if times[k] < times[k - 1]:
            raise _err(path, lines[k], f"timestamp {times[k]!r} before the previous one ({times[k - 1]!r}, "
                       f"line {lines[k - 1]}): the list must be sorted by time")


@dataclass
class _Image:
    """A listed image: its path and where it was named (``FILE:LINE`` or the file itself)."""

    path: Path
    where: str

    def error(self, msg) -> LayoutError:
        return LayoutError(f"{self.where}: {msg}")


def _file_list(path: Path, folder: Path, what: str) -> tuple[np.ndarray, list[_Image], list[int]]:
    """A TUM ``timestamp filename`` list: timestamps (strictly increasing), the images (each checked
    to exist) and the line of each entry."""
    rows = _rows(path)
    _nonempty(path, rows, what)
    times, images, lines = [], [], []
    for n, f in rows:
        if len(f) < 2:
            raise _err(path, n, f"expected `timestamp filename`, got {len(f)} field(s)")
        times.append(_finite(path, n, f[0], "timestamp"))
        img = folder / f[1]
        if not img.is_file():
            raise _err(path, n, f"{f[1]}: no such file")
        images.append(_Image(img, f"{path}:{n}: {f[1]}"))
        lines.append(n)
    _check_increasing(path, lines, times)
    return np.array(times, dtype=np.float64), images, lines


def _scalar_file(path: Path, what: str) -> float:
    rows = _rows(path)
    _nonempty(path, rows, what)
    n, f = rows[0]
    v = _finite(path, n, f[0], what)
    if v <= 0:
        raise _err(path, n, f"{what} {v} is not positive")
    return v


def read_intrinsics_txt(path: Path) -> tuple[tuple[int, int], tuple[float, float, float, float]]:
    """((width, height), (fx, fy, cx, cy)) from a ``width height fx fy cx cy`` line."""
    rows = _rows(path)
    _nonempty(path, rows, "intrinsics")
    n, f = rows[0]
    if len(f) != 6:
        raise _err(path, n, f"expected `width height fx fy cx cy`, got {len(f)} field(s)")
    v = [_finite(path, n, x, name) for x, name in zip(f, ("width", "height", "fx", "fy", "cx", "cy"))]
    if v[0] != int(v[0]) or v[1] != int(v[1]) or v[0] < 1 or v[1] < 1:
        raise _err(path, n, f"size {f[0]}x{f[1]} is not a positive whole number of pixels")
    if v[2] <= 0 or v[3] <= 0:
        raise _err(path, n, f"focal lengths {f[2]}, {f[3]} must be positive")
    return (int(v[0]), int(v[1])), (v[2], v[3], v[4], v[5])


# --------------------------------------------------------------------------------------------------
# Poses


def quat_to_matrix(q) -> np.ndarray:
    """Rotation of the unit quaternion (qx, qy, qz, qw); [..., 4] -> [..., 3, 3]."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def _pose_list(path: Path, resets: bool = False):
    """A TUM trajectory ``t tx ty tz qx qy qz qw``: times [N], translations [N, 3] (as written),
    unit quaternions [N, 4], lines [N], and with ``resets`` the indices of poses after a ``# reset``."""
    rows = _rows(path, resets)
    _nonempty(path, rows, "poses")
    times, trans, quats, lines, reset_at = [], [], [], [], []
    pending = False
    for n, f in rows:
        if f is _RESET:
            pending = True
            continue
        if len(f) != 8:
            raise _err(path, n, f"expected `timestamp tx ty tz qx qy qz qw`, got {len(f)} field(s)")
        t = _finite(path, n, f[0], "timestamp")
        v = [_number(path, n, x, name) for x, name in zip(f[1:], ("tx", "ty", "tz", "qx", "qy", "qz", "qw"))]
        if not all(math.isfinite(x) for x in v):
            raise _err(path, n, "pose has a NaN or inf")
        q = np.array(v[3:])
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            raise _err(path, n, f"quaternion (qx qy qz qw) has norm {norm:.6g}, not 1")
        if pending:
            reset_at.append(len(times))
            pending = False
        times.append(t)
        trans.append(v[:3])
        quats.append(q / norm)
        lines.append(n)
    _check_increasing(path, lines, times)
    out = (np.array(times), np.array(trans, dtype=np.float64), np.array(quats), lines)
    return out + (np.array(reset_at, dtype=np.int64),) if resets else out


def _poses(trans_mm: np.ndarray, quats: np.ndarray) -> np.ndarray:
    t = np.zeros((len(trans_mm), 4, 4))
    t[:, :3, :3] = quat_to_matrix(quats)
    t[:, :3, 3] = trans_mm
    t[:, 3, 3] = 1.0
    return t


def slerp(q0: np.ndarray, q1: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions [N, 4] at fractions f [N] (the shorter arc)."""
    q1 = np.where((np.sum(q0 * q1, axis=-1) < 0)[:, None], -q1, q1)
    # Half the angle between them, well conditioned for small angles.
    theta = 2.0 * np.arctan2(np.linalg.norm(q1 - q0, axis=-1), np.linalg.norm(q1 + q0, axis=-1))
    s = np.sin(theta)
    small = s < 1e-12
    safe = np.where(small, 1.0, s)
    w0 = np.where(small, 1.0 - f, np.sin((1.0 - f) * theta) / safe)
    w1 = np.where(small, f, np.sin(f * theta) / safe)
    q = w0[:, None] * q0 + w1[:, None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def interpolate_poses(times, trans, quats, query, max_gap: float = MAX_POSE_GAP_S):
    """Poses at the ``query`` times from samples (times [M] strictly increasing, translations [M, 3],
    unit quaternions [M, 4]): a sample at exactly the time, else linear translation and slerp rotation
    between the bracketing samples when they lie at most ``max_gap`` apart. Returns 4x4 poses [K]
    (translation in the samples' unit) and a bool [K] of the query times that got one (others are
    left as NaN)."""
    times = np.asarray(times, dtype=np.float64)
    query = np.asarray(query, dtype=np.float64)
    out = np.full((len(query), 4, 4), np.nan)
    if len(times) == 0 or len(query) == 0:
        return out, np.zeros(len(query), dtype=bool)
    i0 = np.searchsorted(times, query, side="right") - 1
    exact = (i0 >= 0) & (times[np.clip(i0, 0, None)] == query)
    i1 = i0 + 1
    inside = (i0 >= 0) & (i1 < len(times))
    a, b = np.clip(i0, 0, len(times) - 1), np.clip(i1, 0, len(times) - 1)
    ok_between = inside & ~exact & ((times[b] - times[a]) <= max_gap)
    ok = exact | ok_between
    f = np.zeros(len(query))
    den = np.where(ok_between, times[b] - times[a], 1.0)
    f[ok_between] = ((query - times[a]) / den)[ok_between]
    f[exact] = 0.0
    b = np.where(exact, a, b)
    tr = trans[a] + f[:, None] * (trans[b] - trans[a])
    q = slerp(quats[a], quats[b], f)
    poses = _poses(tr, q)
    out[ok] = poses[ok]
    return out, ok


def _read_4x4(path: Path) -> np.ndarray:
    """A 7-Scenes pose file: a rigid 4x4 (four lines of four numbers), projected onto SO(3)."""
    rows = _rows(path)
    if len(rows) != 4:
        raise _err(path, rows[4][0] if len(rows) > 4 else max([1] + [n + 1 for n, _ in rows]),
                   f"expected 4 rows of a 4x4 pose, got {len(rows)}")
    m = np.zeros((4, 4))
    for i, (n, f) in enumerate(rows):
        if len(f) != 4:
            raise _err(path, n, f"expected 4 numbers, got {len(f)}")
        for j, x in enumerate(f):
            m[i, j] = _number(path, n, x, f"element ({i + 1}, {j + 1})")
        if not np.all(np.isfinite(m[i])):
            raise _err(path, n, "pose has a NaN or inf")
    if np.max(np.abs(m[3] - [0, 0, 0, 1])) > LAST_ROW_TOL:
        raise _err(path, rows[3][0], f"not a rigid transform: last row {m[3].tolist()} is not 0 0 0 1")
    r = m[:3, :3]
    for i in range(3):
        bad = abs(np.linalg.norm(r[i]) - 1.0) > ROTATION_TOL or any(
            abs(float(r[i] @ r[k])) > ROTATION_TOL for k in range(i))
        if bad:
            err = float(np.max(np.abs(r @ r.T - np.eye(3))))
            raise _err(path, rows[i][0], f"not a rigid transform: the rotation's rows are not orthonormal "
                       f"(|R R^T - I| up to {err:.3g})")
    if np.linalg.det(r) < 0:
        raise _err(path, rows[0][0], "not a rigid transform: the rotation is a reflection (det < 0)")
    u, _, vt = np.linalg.svd(r)
    m[:3, :3] = u @ vt
    return m


# --------------------------------------------------------------------------------------------------
# Association (TUM associate.py)


def associate(first, second, max_difference: float = MAX_DIFFERENCE_S) -> list[tuple[int, int]]:
    """Index pairs (i, j), sorted by i, as TUM's associate.py pairs timestamps (offset 0): every pair
    with |first[i] - second[j]| < max_difference, taken by increasing difference (ties by first then
    second time), each index at most once. Both lists strictly increasing."""
    a = np.asarray(first, dtype=np.float64)
    b = np.asarray(second, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        return []
    slack = max_difference * 1e-6 + 1e-9
    lo = np.searchsorted(b, a - max_difference - slack, side="left")
    hi = np.searchsorted(b, a + max_difference + slack, side="right")
    ii = np.repeat(np.arange(len(a)), hi - lo)
    jj = np.concatenate([np.arange(l, h) for l, h in zip(lo, hi)]) if len(ii) else np.zeros(0, dtype=np.int64)
    diff = np.abs(a[ii] - b[jj])
    keep = diff < max_difference
    ii, jj, diff = ii[keep], jj[keep], diff[keep]
    order = np.lexsort((jj, ii, diff))
    used_a = np.zeros(len(a), dtype=bool)
    used_b = np.zeros(len(b), dtype=bool)
    pairs = []
    for k in order:
        i, j = ii[k], jj[k]
        if not used_a[i] and not used_b[j]:
            used_a[i] = used_b[j] = True
            pairs.append((int(i), int(j)))
    pairs.sort()
    return pairs


# --------------------------------------------------------------------------------------------------
# Images


def _png_header(img: _Image):
    try:
        with open(img.path, "rb") as fh:
            head = fh.read(33)
    except OSError as e:
        raise img.error(f"cannot read: {e}") from None
    if len(head) < 33 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise img.error("not a PNG file")
    w, h = struct.unpack(">II", head[16:24])
    return w, h, head[24], head[25]


def _decode(img: _Image):
    from PIL import Image

    try:
        im = Image.open(img.path)
        im.load()
    except Exception as e:  # noqa: BLE001  (pillow raises OSError, SyntaxError, ValueError, zlib.error ...)
        raise img.error(f"cannot decode (truncated or corrupt): {e}") from None
    return im


def read_rgb(img: _Image, size: tuple[int, int]) -> np.ndarray:
    """uint8 [H, W, 3] of an 8-bit colour (or grey) image, checked to be ``size`` (width, height)."""
    im = _decode(img)
    if im.size != tuple(size):
        raise img.error(f"is {im.size[0]}x{im.size[1]} px, expected {size[0]}x{size[1]}")
    if im.mode not in ("RGB", "RGBA", "L", "LA", "P", "CMYK", "YCbCr"):
        raise img.error(f"colour mode {im.mode} is not an 8-bit colour image")
    return np.asarray(im.convert("RGB"))


def read_depth16(img: _Image, size: tuple[int, int]) -> np.ndarray:
    """uint16 [H, W] of a 16-bit greyscale PNG, checked to be ``size`` (width, height)."""
    w, h, bits, colour = _png_header(img)
    if bits != 16 or colour != 0:
        kinds = {0: "greyscale", 2: "RGB", 3: "palette", 4: "grey+alpha", 6: "RGBA"}
        raise img.error(f"is a {bits}-bit {kinds.get(colour, f'colour type {colour}')} PNG; depth must be "
                        "16-bit greyscale")
    if (w, h) != tuple(size):
        raise img.error(f"is {w}x{h} px, expected {size[0]}x{size[1]}")
    im = _decode(img)
    a = np.asarray(im)
    if a.shape != (h, w):
        raise img.error(f"decoded to shape {a.shape}, expected ({h}, {w})")
    return a.astype(np.uint16)


# --------------------------------------------------------------------------------------------------
# Mapping onto the model (runtime/src/resize.rs)


def field_of_view_deg(f: float, c: float, n: int) -> float:
    """Field of view (degrees) of an axis of n pixels, centres at integers, focal f, principal point c."""
    return math.degrees(math.atan((c + 0.5) / f) + math.atan((n - 0.5 - c) / f))


def _f32(v: float) -> float:
    return float(np.float32(v))


def _round_half_away(x: float) -> int:
    return int(math.floor(abs(x) + 0.5)) * (1 if x >= 0 else -1)


@dataclass(frozen=True)
class _Axis:
    start: int  # Q16.16 source position of model index 0
    step: int  # Q16.16 source pixels per model pixel
    src: int
    dst: int

    def positions(self) -> np.ndarray:
        p = self.start + np.arange(self.dst, dtype=np.int64) * self.step
        return np.clip(p, 0, (self.src - 1) << _Q)

    def taps(self):
        """Lower index, upper index and the upper's Q11 weight, per model index (as resize.rs tap)."""
        p = self.positions()
        i0 = p >> _Q
        frac = (p & (_ONE - 1)) >> (_Q - _WBITS)
        i1 = np.minimum(np.where(frac == 0, i0, i0 + 1), self.src - 1)
        return i0, i1, frac

    def nearest(self) -> np.ndarray:
        return np.minimum((self.positions() + (_ONE >> 1)) >> _Q, self.src - 1)


@dataclass(frozen=True)
class CropResize:
    """The crop-and-resize that makes a camera frame look like the model's input (resize.rs)."""

    x: _Axis
    y: _Axis

    @property
    def identity(self) -> bool:
        return all(a.start == 0 and a.step == _ONE and a.src == a.dst for a in (self.x, self.y))

    def source_of(self, u: float, v: float) -> tuple[float, float]:
        """The camera position (pixels) model pixel (u, v) samples, as the fixed point holds it."""
        return (self.x.start + u * self.x.step) / _ONE, (self.y.start + v * self.y.step) / _ONE

    def rgb(self, frame: np.ndarray) -> np.ndarray:
        """uint8 [H', W', 3] from uint8 [H, W, 3]: bilinear, Q11 weights, one rounding."""
        y0, y1, wy = self.y.taps()
        x0, x1, wx = self.x.taps()
        f = frame.astype(np.int64)
        wy, wx = wy[:, None, None], wx[None, :, None]
        wy0, wx0 = _WONE - wy, _WONE - wx
        acc = (f[y0][:, x0] * (wx0 * wy0) + f[y0][:, x1] * (wx * wy0)
               + f[y1][:, x0] * (wx0 * wy) + f[y1][:, x1] * (wx * wy))
        return ((acc + (1 << (2 * _WBITS - 1))) >> (2 * _WBITS)).astype(np.uint8)

    def nearest(self, frame: np.ndarray) -> np.ndarray:
        """[H', W'] from [H, W]: the nearest source pixel, no blending."""
        return frame[self.y.nearest()][:, self.x.nearest()]


def crop_resize(camera, frame_size, model=MODEL_INTRINSICS, input_size=MODEL_INPUT_SIZE,
                source: str = "camera") -> CropResize:
    """The mapping for a camera (fx, fy, cx, cy) at frame_size (width, height) onto the model
    (fx', fy', cx', cy') at input_size (rows, columns); LayoutError if the camera's view does not
    cover the model's (``source`` says where the camera's intrinsics came from)."""
    fw, fh = frame_size
    ih, iw = input_size
    cam = [_f32(v) for v in camera]
    mod = [_f32(v) for v in model]
    if not all(math.isfinite(v) for v in cam + mod) or min(cam[0], cam[1], mod[0], mod[1]) <= 0:
        raise LayoutError(f"{source}: intrinsics {tuple(camera)} are not finite with positive focal lengths")
    sx, sy = cam[0] / mod[0], cam[1] / mod[1]
    ox, oy = cam[2] - mod[2] * sx, cam[3] - mod[3] * sy
    outside = []
    for name, o, s, src, dst in (("horizontally", ox, sx, fw, iw), ("vertically", oy, sy, fh, ih)):
        lo, hi = o - 0.5 * s, o + (dst - 0.5) * s
        over = max(-0.5 - lo, hi - (src - 0.5))
        if over > COVER_EPS:
            outside.append(f"{over:.1f} px {name}")
    if outside:
        cf = (field_of_view_deg(cam[0], cam[2], fw), field_of_view_deg(cam[1], cam[3], fh))
        mf = (field_of_view_deg(mod[0], mod[2], iw), field_of_view_deg(mod[1], mod[3], ih))
        raise LayoutError(
            f"{source}: the camera's field of view, {cf[0]:.1f} x {cf[1]:.1f} degrees (fx {camera[0]:g} fy "
            f"{camera[1]:g} cx {camera[2]:g} cy {camera[3]:g} at {fw}x{fh}), does not cover the model's "
            f"{mf[0]:.1f} x {mf[1]:.1f} degrees ({iw}x{ih}): the model's view would reach "
            f"{' and '.join(outside)} outside the frame. Frames are only cropped and scaled, never "
            "extended past their edges (the runtime refuses the same camera); give the camera's true "
            "intrinsics if these are not, or use a camera at least as wide as the model's")
    ax = lambda o, s, src, dst: _Axis(_round_half_away(o * _ONE), _round_half_away(s * _ONE), src, dst)  # noqa: E731
    return CropResize(ax(ox, sx, fw, iw), ax(oy, sy, fh, ih))


# --------------------------------------------------------------------------------------------------
# Plans and frames


@dataclass
class Plan:
    """A sequence's frames, checked and associated, before any image is decoded."""

    folder: Path
    layout: str
    timestamps: np.ndarray  # float64 [N], seconds
    rgb: list  # [N] _Image
    depth: list  # [N] _Image or None (no depth: zeros)
    depth_units_per_mm: float
    depth_invalid: tuple  # raw PNG values meaning no depth
    poses: np.ndarray  # float64 [N, 4, 4], camera to world, mm
    jumps: np.ndarray  # int64 frame indices with a cut before them
    size: tuple  # (width, height) of the frames
    intrinsics: tuple  # (fx, fy, cx, cy) at size
    intrinsics_source: str
    notes: list = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.folder.name


@dataclass
class Frames:
    name: str
    layout: str
    rgb: np.ndarray  # uint8 [N, H, W, 3]
    depth: np.ndarray  # float32 mm [N, H, W], 0 = invalid
    poses: np.ndarray  # float64 [N, 4, 4], camera to world, mm
    intrinsics: tuple  # fx, fy, cx, cy at this size
    jumps: np.ndarray  # int64
    timestamps: np.ndarray  # float64 [N]


def _resolve_intrinsics(folder: Path, given, default, default_size, default_source: str):
    """((width, height) or None, (fx, fy, cx, cy), where they came from): the argument, else
    intrinsics.txt, else the default (at default_size)."""
    if given is not None:
        k = tuple(float(v) for v in given)
        if len(k) != 4:
            raise LayoutError(f"{folder}: intrinsics argument {given!r} is not (fx, fy, cx, cy)")
        return None, k, "the intrinsics argument"
    if (folder / "intrinsics.txt").is_file():
        size, k = read_intrinsics_txt(folder / "intrinsics.txt")
        return size, k, str(folder / "intrinsics.txt")
    if default is None:
        raise LayoutError(default_source)
    return default_size, default, default_source


def _frame_size(first: _Image, size):
    """The frame size: as stated (and then every image is checked against it), else the first rgb's."""
    if size is not None:
        return size
    from PIL import Image

    try:
        with Image.open(first.path) as im:
            return im.size
    except Exception as e:  # noqa: BLE001
        raise first.error(f"cannot open: {e}") from None


def _key(t: float) -> int:
    return int(round(t * 1e6))


def _keys_in(path: Path, lines, times, index: dict[int, int], what: str) -> list[int]:
    out = []
    for n, t in zip(lines, times):
        k = _key(t)
        if k not in index:
            raise _err(path, n, f"timestamp {t:.6f} is not in rgb.txt ({what} must use the rgb timestamps)")
        out.append(index[k])
    return out


def _plan_recording(folder: Path, intrinsics) -> Plan:
    times, rgb, _ = _file_list(folder / "rgb.txt", folder, "rgb frames")
    index = {_key(t): i for i, t in enumerate(times)}
    scale = _scalar_file(folder / "depth_scale.txt", "depth PNG units per mm")
    size, k, src = _resolve_intrinsics(folder, intrinsics, None, None,
                                       f"{folder / 'intrinsics.txt'}: missing (a recording states its network view)")
    gt_path = folder / "groundtruth.txt"
    refuse = ("a recording without ground-truth poses (a live camera) cannot be used for training or "
              "evaluation; read_recording_predictions reads what it predicted")
    if not gt_path.is_file():
        raise _err(gt_path, None, f"missing: {refuse}")
    if not [r for r in _rows(gt_path)]:
        raise _err(gt_path, 1, f"no poses: {refuse}")
    gt_t, gt_tr, gt_q, gt_lines = _pose_list(gt_path)
    gt_idx = _keys_in(gt_path, gt_lines, gt_t, index, "groundtruth.txt")
    traj_path = folder / "trajectory.txt"
    tr_t, _, _, tr_lines, resets = _pose_list(traj_path, resets=True) if _rows(traj_path) else ([], [], [], [], [])
    tr_idx = _keys_in(traj_path, tr_lines, tr_t, index, "trajectory.txt")
    reset_frames = sorted({tr_idx[r] for r in resets})
    depth = [None] * len(times)
    gd_list = folder / "gt_depth.txt"
    if gd_list.is_file() and _rows(gd_list):
        gd_t, gd_img, gd_lines = _file_list(gd_list, folder, "true depth frames")
        for i, img in zip(_keys_in(gd_list, gd_lines, gd_t, index, "gt_depth.txt"), gd_img):
            depth[i] = img
    poses = np.full((len(times), 4, 4), np.nan)
    poses[gt_idx] = _poses(gt_tr, gt_q)
    keep = np.zeros(len(times), dtype=bool)
    keep[gt_idx] = True
    kept = np.flatnonzero(keep)
    # A cut before frame r lands on the first frame kept at or after it.
    jumps = sorted({int(np.searchsorted(kept, r)) for r in reset_frames} - {0, len(kept)})
    notes = []
    if not keep.all():
        notes.append(f"{folder.name}: {len(kept)} of {len(times)} frames; dropped {int((~keep).sum())} rgb frames "
                     "without a pose in groundtruth.txt")
    no_depth = sum(depth[i] is None for i in kept)
    if no_depth:
        notes.append(f"{folder.name}: {no_depth} of {len(kept)} frames without true depth (gt_depth.txt does not "
                     "list them): depth 0")
    info = {}
    for n, f in _rows(folder / "recording.txt"):
        s = " ".join(f)
        if "=" in s:
            a, b = s.split("=", 1)
            info[a.strip()] = b.strip()
    if info.get("complete") == "false":
        notes.append(f"{folder.name}: recording.txt says complete = false (the recording did not end cleanly)")
    return Plan(folder, "recording", times[kept], [rgb[i] for i in kept], [depth[i] for i in kept], scale, (0,),
                poses[kept], np.array(jumps, dtype=np.int64), size, k, src, notes)


def _tum_default_intrinsics(folder: Path):
    for cam, k in TUM_INTRINSICS.items():
        if cam in folder.name:
            return k, f"{folder}: TUM {cam} intrinsics (by the folder name)"
    return None, (f"{folder}: no intrinsics: no intrinsics argument, no intrinsics.txt, and the folder name names "
                  "no TUM camera (freiburg1, freiburg2, freiburg3)")


def _plan_tum(folder: Path, intrinsics, max_difference: float, max_pose_gap: float) -> Plan:
    rgb_t, rgb, rgb_lines = _file_list(folder / "rgb.txt", folder, "rgb frames")
    d_t, depth, _ = _file_list(folder / "depth.txt", folder, "depth frames")
    default, src = _tum_default_intrinsics(folder)
    size, k, src = _resolve_intrinsics(folder, intrinsics, default, TUM_SIZE, src)
    gt_path = folder / "groundtruth.txt"
    if not gt_path.is_file():
        raise _err(gt_path, None, "missing: TUM frames need ground-truth poses for training or evaluation")
    gt_t, gt_tr, gt_q, _ = _pose_list(gt_path)
    pairs = associate(rgb_t, d_t, max_difference)
    if not pairs:
        raise _err(folder / "rgb.txt", rgb_lines[0],
                   f"no usable association: no rgb frame has a depth frame in depth.txt within {max_difference} s")
    ri = np.array([p[0] for p in pairs])
    di = np.array([p[1] for p in pairs])
    poses, ok = interpolate_poses(gt_t, gt_tr * 1000.0, gt_q, rgb_t[ri], max_pose_gap)
    if not ok.any():
        raise _err(gt_path, 1, f"no usable association: no associated rgb time lies between ground-truth samples "
                   f"at most {max_pose_gap} s apart (groundtruth.txt spans {gt_t[0]:.6f} .. {gt_t[-1]:.6f} s, rgb.txt "
                   f"{rgb_t[0]:.6f} .. {rgb_t[-1]:.6f} s)")
    notes = []
    if len(pairs) < len(rgb_t) or len(pairs) < len(d_t) or not ok.all():
        notes.append(f"{folder.name}: {int(ok.sum())} of {len(rgb_t)} rgb frames kept; dropped "
                     f"{len(rgb_t) - len(pairs)} without a depth frame within {max_difference} s and "
                     f"{int((~ok).sum())} without a ground-truth pose (no samples at most {max_pose_gap} s apart "
                     f"around them); {len(d_t) - len(pairs)} depth frames unmatched")
    ri, di = ri[ok], di[ok]
    return Plan(folder, "tum", rgb_t[ri], [rgb[i] for i in ri], [depth[i] for i in di], TUM_DEPTH_UNITS_PER_MM,
                (0,), poses[ok], np.zeros(0, dtype=np.int64), size, k, src, notes)


_FRAME = re.compile(r"^frame-(\d{6})\.pose\.txt$")


def _plan_7scenes(folder: Path, intrinsics) -> Plan:
    numbers = sorted(int(m.group(1)) for p in folder.iterdir() if (m := _FRAME.match(p.name)))
    if not numbers:
        raise _err(folder / "frame-000000.pose.txt", None, "missing: no 7-Scenes frames")
    for want, got in enumerate(numbers):
        if want != got:
            raise _err(folder / f"frame-{want:06d}.pose.txt", None,
                       f"missing: frames must be numbered contiguously from 0 (frame-{got:06d}.pose.txt follows "
                       f"frame-{want - 1:06d}.pose.txt)")
    rgb, depth, poses = [], [], []
    for i in numbers:
        stem = folder / f"frame-{i:06d}"
        colour = next((p for p in (Path(f"{stem}.color.png"), Path(f"{stem}.color.jpg")) if p.is_file()), None)
        if colour is None:
            raise _err(Path(f"{stem}.color.png"), None, f"missing (nor .color.jpg; frame-{i:06d}.pose.txt exists)")
        d = Path(f"{stem}.depth.png")
        if not d.is_file():
            raise _err(d, None, f"missing (frame-{i:06d}.pose.txt exists)")
        rgb.append(_Image(colour, str(colour)))
        depth.append(_Image(d, str(d)))
        m = _read_4x4(Path(f"{stem}.pose.txt"))
        m[:3, 3] *= 1000.0
        poses.append(m)
    size, k, src = _resolve_intrinsics(folder, intrinsics, SEVEN_SCENES_INTRINSICS, SEVEN_SCENES_SIZE,
                                       f"{folder}: 7-Scenes' published intrinsics")
    t = np.arange(len(numbers), dtype=np.float64) / SEVEN_SCENES_FPS
    return Plan(folder, "7scenes", t, rgb, depth, 1.0, (0, 65535), np.stack(poses), np.zeros(0, dtype=np.int64),
                size, k, src, [])


def plan_sequence(folder, layout: str | None = None, *, intrinsics=None, max_difference: float = MAX_DIFFERENCE_S,
                  max_pose_gap: float = MAX_POSE_GAP_S) -> Plan:
    """Parse and check a recording, TUM or 7-Scenes folder (its lists, poses and associations; images
    are checked to exist, not decoded). ``intrinsics`` (fx, fy, cx, cy) overrides the folder's."""
    folder = Path(folder)
    layout = layout or detect_layout(folder)
    if layout == "recording":
        plan = _plan_recording(folder, intrinsics)
    elif layout == "tum":
        plan = _plan_tum(folder, intrinsics, max_difference, max_pose_gap)
    elif layout == "7scenes":
        plan = _plan_7scenes(folder, intrinsics)
    elif layout == "dsn-sim":
        raise LayoutError(f"{folder}: a dsn-sim folder: read it with data.load_sequence")
    else:
        raise LayoutError(f"{folder}: unknown layout {layout!r} (one of {', '.join(LAYOUTS)})")
    plan.size = _frame_size(plan.rgb[0], plan.size)
    return plan


def load_frames(plan: Plan, model: bool = True, input_size=MODEL_INPUT_SIZE, model_intrinsics=MODEL_INTRINSICS) -> Frames:
    """Decode the plan's frames: at the camera's own size and intrinsics (``model=False``), or mapped
    onto the model's (LayoutError if the camera cannot cover it; checked before decoding)."""
    w, h = plan.size
    n = len(plan.rgb)
    mapping = None
    out_k, out_hw = plan.intrinsics, (h, w)
    if model:
        mapping = crop_resize(plan.intrinsics, plan.size, model_intrinsics, input_size, plan.intrinsics_source)
        out_k, out_hw = tuple(float(v) for v in model_intrinsics), tuple(input_size)
        if mapping.identity:
            mapping = None
    rgb = np.zeros((n, *out_hw, 3), dtype=np.uint8)
    depth = np.zeros((n, *out_hw), dtype=np.float32)
    invalid = np.array(plan.depth_invalid, dtype=np.uint16)
    for i in range(n):
        frame = read_rgb(plan.rgb[i], plan.size)
        rgb[i] = frame if mapping is None else mapping.rgb(frame)
        if plan.depth[i] is not None:
            raw = read_depth16(plan.depth[i], plan.size)
            raw = np.where(np.isin(raw, invalid), np.uint16(0), raw)
            if mapping is not None:
                raw = mapping.nearest(raw)
            depth[i] = raw.astype(np.float32) / plan.depth_units_per_mm
    return Frames(plan.name, plan.layout, rgb, depth, plan.poses.copy(), out_k, plan.jumps.copy(),
                  plan.timestamps.copy())


def read_sequence(folder, model: bool = True, **options) -> Frames:
    """plan_sequence then load_frames."""
    return load_frames(plan_sequence(folder, **options), model)


# --------------------------------------------------------------------------------------------------
# What a recording predicted


@dataclass
class Predictions:
    timestamps: np.ndarray  # float64 [N], the rgb.txt times
    depth: np.ndarray  # float32 mm [N, H, W], the predicted depth (0 where depth.txt lists no frame)
    poses: np.ndarray  # float64 [N, 4, 4], predicted camera to world, mm; NaN where trajectory.txt has none
    segment_start: np.ndarray  # bool [N], frames after a `# reset`
    intrinsics: tuple  # fx, fy, cx, cy of the network view


def read_recording_predictions(folder) -> Predictions:
    """The predicted depth and trajectory of a recording, on the rgb.txt frames (no mapping: the
    network view). Each segment's poses are in that segment's own world."""
    folder = Path(folder)
    times, rgb, _ = _file_list(folder / "rgb.txt", folder, "rgb frames")
    index = {_key(t): i for i, t in enumerate(times)}
    scale = _scalar_file(folder / "depth_scale.txt", "depth PNG units per mm")
    size, k = read_intrinsics_txt(folder / "intrinsics.txt")
    depth = np.zeros((len(times), size[1], size[0]), dtype=np.float32)
    if _rows(folder / "depth.txt"):
        d_t, d_img, d_lines = _file_list(folder / "depth.txt", folder, "depth frames")
        for i, img in zip(_keys_in(folder / "depth.txt", d_lines, d_t, index, "depth.txt"), d_img):
            depth[i] = read_depth16(img, size).astype(np.float32) / scale
    poses = np.full((len(times), 4, 4), np.nan)
    start = np.zeros(len(times), dtype=bool)
    traj = folder / "trajectory.txt"
    if _rows(traj):
        t, tr, q, lines, resets = _pose_list(traj, resets=True)
        idx = _keys_in(traj, lines, t, index, "trajectory.txt")
        poses[idx] = _poses(tr, q)
        start[[idx[r] for r in resets]] = True
    return Predictions(times, depth, poses, start, k)
