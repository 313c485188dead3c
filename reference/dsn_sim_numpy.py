#!/usr/bin/env python3
"""An independent numpy simulator of the dsn numeric contracts (docs/numerics.md) that reads a blob
(docs/blob-format.md) and runs a sequence of RGB8 frames through it.

Usage:
    dsn_sim_numpy.py BLOB FRAMES OUT [--reset-at I,J,...]
    dsn_sim_numpy.py --version

FRAMES is raw bytes: N frames of H x W x 3 RGB8, rows top to bottom (N = file size / (H*W*3)).
OUT receives, for every frame in order: the disparity tensor's bytes, the pose tensor's bytes, then
every state tensor's bytes in table order (h0, c0, h1, c1, ...), each exactly as the blob stores the
tensor (little endian, its dtype). The state is zero before frame 0 and before every frame listed in
--reset-at.

It implements the f16 and int8 contracts (a blob is all f16 or all int8); f32 layers are refused. Only numpy is needed
(reference/requirements-ci.txt pins it).
"""

import argparse
import struct
import sys

import numpy as np

# Stamped into tests/data/numpy_digests.txt: raise it whenever a change here changes what is computed.
VERSION = "dsn_sim_numpy 1"

F32 = np.float32
F16 = np.float16

# ---------------------------------------------------------------- blob format v1

MAGIC = b"DSNBLOB\0"
DTYPES = {0: ("f32", "<f4"), 1: ("i8", "i1"), 2: ("i16", "<i2"), 3: ("f16", "<f2"), 4: ("i32", "<i4")}
OPS = {1: "conv", 2: "conv_transpose", 3: "concat", 4: "activation", 5: "conv_lstm",
       6: "disparity_head", 7: "pose_head"}
PRECISIONS = {0: "f32", 1: "int8", 2: "f16"}
ACTS = {0: "none", 1: "relu", 2: "leaky_relu", 3: "sigmoid", 4: "tanh"}
NONE = 0xFFFF
REGION_WEIGHTS, REGION_PERSISTENT, REGION_SCRATCH = 0, 1, 2


class Blob:
    """The parts of a blob the simulator needs. Trusts a blob that dsn-core accepted; checks only
    what it relies on."""

    def __init__(self, data):
        if data[:8] != MAGIC:
            raise ValueError("not a dsn blob")
        h = struct.unpack_from("<16I", data, 8)
        (version, header_len, total_len, _crc, meta_off, _meta_len, tens_off, tens_n,
         lay_off, lay_n, str_off, str_len, w_off, w_len, _pers, _scratch) = h
        if version != 1 or header_len != 128 or total_len != len(data):
            raise ValueError("unsupported or damaged blob")
        m = data[meta_off:meta_off + 128]
        self.height, self.width, self.channels = struct.unpack_from("<3H", m, 0)
        vals = struct.unpack_from("<12f", m, 8)
        self.disp_a, self.disp_b = F32(vals[4]), F32(vals[5])
        self.pose_scale = np.array(vals[6:12], dtype=F32)
        self.input, self.disparity, self.pose, self.state_count = struct.unpack_from("<4H", m, 56)
        strings = data[str_off:str_off + str_len]
        weights = data[w_off:w_off + w_len]
        self.tensors = []
        for i in range(tens_n):
            r = data[tens_off + 40 * i:tens_off + 40 * (i + 1)]
            region, dtype = r[0], r[1]
            dims = struct.unpack_from("<4H", r, 4)
            offset, length = struct.unpack_from("<2I", r, 12)
            scale, = struct.unpack_from("<f", r, 20)
            zero_point, = struct.unpack_from("<i", r, 24)
            name_off, = struct.unpack_from("<I", r, 28)
            name_len, = struct.unpack_from("<H", r, 32)
            t = {
                "region": region, "dtype": DTYPES[dtype][0], "np": DTYPES[dtype][1], "dims": dims,
                "scale": F32(scale), "zero_point": zero_point,
                "name": strings[name_off:name_off + name_len].decode(),
            }
            if region == REGION_WEIGHTS:
                t["data"] = np.frombuffer(weights[offset:offset + length], dtype=t["np"]).reshape(dims)
            self.tensors.append(t)
        self.layers = []
        for i in range(lay_n):
            r = data[lay_off + 40 * i:lay_off + 40 * (i + 1)]
            ins = [t for t in struct.unpack_from("<4H", r, 8) if t != NONE]
            outs = [t for t in struct.unpack_from("<2H", r, 16) if t != NONE]
            weight, bias = struct.unpack_from("<2H", r, 20)
            slope, = struct.unpack_from("<f", r, 24)
            name_off, = struct.unpack_from("<I", r, 28)
            name_len, = struct.unpack_from("<H", r, 32)
            self.layers.append({
                "op": OPS[r[0]], "precision": PRECISIONS[r[1]], "act": ACTS[r[2]], "kernel": r[3],
                "stride": r[4], "pad": r[5], "inputs": ins, "outputs": outs, "weight": weight,
                "bias": bias, "slope": F32(slope),
                "name": strings[name_off:name_off + name_len].decode(),
            })
        self.states = [i for i, t in enumerate(self.tensors) if t["region"] == REGION_PERSISTENT]

    def shape(self, t):
        d = self.tensors[t]["dims"]
        return (d[0], d[1], d[2])


# ---------------------------------------------------------------- f16: transcendentals in f32

def bits(u):
    return np.array([u], dtype=np.uint32).view(F32)[0]


LOG2E = bits(0x3FB8AA3B)
EXP2_C = [bits(b) for b in (0x3F317218, 0x3E75FDF0, 0x3D635847, 0x3C1D955B, 0x3AAEC3FF, 0x39218489,
                            0x377FE5FE)]
TANH_C = [bits(b) for b in (0xBEAAAAAB, 0x3E088889, 0xBD5D0DD1, 0x3CB327A4)]
ONE, HALF, ZERO = F32(1.0), F32(0.5), F32(0.0)


def exp_neg(a):
    """e^-a for float32 a in [0, 87] (numerics.md, f16 section)."""
    t = -(a * LOG2E)
    n = np.floor(t + HALF)
    n = np.maximum(n, F32(-126.0))
    f = t - n
    p = EXP2_C[6]
    for c in reversed(EXP2_C[:6]):
        p = p * f + c
    p = p * f + ONE
    scale = ((n.astype(np.int32) + 127).astype(np.uint32) << np.uint32(23)).view(F32)
    return (p * scale).astype(F32)


def sigmoid16(x):
    x = np.asarray(x, dtype=F32)
    a = np.abs(x)
    a = np.where(a <= F32(87.0), a, F32(87.0)).astype(F32)
    e = exp_neg(a)
    d = ONE + e
    return np.where(x < ZERO, e / d, ONE / d).astype(F32)


def tanh16(x):
    x = np.asarray(x, dtype=F32)
    a = np.abs(x)
    a = np.where(a <= F32(9.0), a, F32(9.0)).astype(F32)
    a2 = a * a
    p = TANH_C[3]
    for c in reversed(TANH_C[:3]):
        p = p * a2 + c
    small = a + a * (a2 * p)
    e = exp_neg(a + a)
    big = (ONE - e) / (ONE + e)
    r = np.where(a < F32(0.25), small, big).astype(F32)
    return np.where(x < ZERO, -r, r).astype(F32)


def act16(x, act, slope):
    """A fused or standalone activation on float32 values (numerics.md)."""
    if act == "none":
        return x
    if act == "relu":
        return np.where(x > ZERO, x, ZERO).astype(F32)
    if act == "leaky_relu":
        return np.where(x >= ZERO, x, x * slope).astype(F32)
    if act == "sigmoid":
        return sigmoid16(x)
    if act == "tanh":
        return tanh16(x)
    raise ValueError(act)


# ---------------------------------------------------------------- f16: convolutions

def valid_range(n_out, n_in, stride, offset):
    """Output indices o in [0, n_out) whose input index o * stride + offset lies in [0, n_in), as
    (first output, count)."""
    first = 0
    while first < n_out and first * stride + offset < 0:
        first += 1
    last = n_out - 1
    while last >= first and last * stride + offset >= n_in:
        last -= 1
    return first, max(0, last - first + 1)


def conv_acc(x, w, bias, stride, pad, out_hw):
    """f32 sums of a conv: x float32 [H, W, Cin], w float32 [K, K, Cin, Cout]. Each element is bias,
    then for ky, kx (taps inside the input only), ci: acc += x * w, in float32."""
    h, wd, cin = x.shape
    k, cout = w.shape[0], w.shape[3]
    ho, wo = out_hw
    acc = np.empty((ho, wo, cout), dtype=F32)
    acc[...] = bias
    for ky in range(k):
        oy0, ny = valid_range(ho, h, stride, ky - pad)
        if ny == 0:
            continue
        iy0 = oy0 * stride + ky - pad
        for kx in range(k):
            ox0, nx = valid_range(wo, wd, stride, kx - pad)
            if nx == 0:
                continue
            ix0 = ox0 * stride + kx - pad
            xs = x[iy0:iy0 + (ny - 1) * stride + 1:stride, ix0:ix0 + (nx - 1) * stride + 1:stride, :]
            sub = acc[oy0:oy0 + ny, ox0:ox0 + nx, :]
            for ci in range(cin):
                sub += xs[:, :, ci:ci + 1] * w[ky, kx, ci, :]
    return acc


def conv_transpose_acc(x, w, bias, stride, pad, out_hw):
    """f32 sums of a transposed conv gathered per output pixel: output (oy, ox) takes tap (ky, kx)
    from input (iy, ix) when oy + pad - ky = iy * stride (and the same for x), in order ky, kx, ci."""
    h, wd, cin = x.shape
    k, cout = w.shape[0], w.shape[3]
    ho, wo = out_hw
    acc = np.empty((ho, wo, cout), dtype=F32)
    acc[...] = bias

    def taps(n_out, n_in, kk):
        # outputs o = i * stride + kk - pad for inputs i in [0, n_in), o in [0, n_out)
        ins = [i for i in range(n_in) if 0 <= i * stride + kk - pad < n_out]
        if not ins:
            return None
        return ins[0], len(ins), ins[0] * stride + kk - pad

    for ky in range(k):
        ty = taps(ho, h, ky)
        if ty is None:
            continue
        iy0, ny, oy0 = ty
        for kx in range(k):
            tx = taps(wo, wd, kx)
            if tx is None:
                continue
            ix0, nx, ox0 = tx
            xs = x[iy0:iy0 + ny, ix0:ix0 + nx, :]
            sub = acc[oy0:oy0 + (ny - 1) * stride + 1:stride, ox0:ox0 + (nx - 1) * stride + 1:stride, :]
            for ci in range(cin):
                sub += xs[:, :, ci:ci + 1] * w[ky, kx, ci, :]
    return acc


# ---------------------------------------------------------------- f16 engine

class F16Engine:
    def __init__(self, blob):
        self.b = blob
        for i, l in enumerate(blob.layers):
            if l["precision"] != "f16":
                raise ValueError(f"layer {i} ({l['name']}): precision {l['precision']} is not simulated")
        self.vals = {}
        self.reset()

    def reset(self):
        for s in self.b.states:
            self.vals[s] = np.zeros(self.b.shape(s), dtype=F16)

    def weights(self, l):
        w = self.b.tensors[l["weight"]]["data"].astype(F32)
        bias = self.b.tensors[l["bias"]]["data"].astype(F32).reshape(-1)
        return w, bias

    def step(self, rgb8):
        b = self.b
        self.vals[b.input] = (rgb8.astype(F32) / F32(255.0)).astype(F16)
        for l in b.layers:
            op = l["op"]
            x = self.vals[l["inputs"][0]].astype(F32)
            if op in ("conv", "conv_transpose"):
                w, bias = self.weights(l)
                y = l["outputs"][0]
                fn = conv_acc if op == "conv" else conv_transpose_acc
                acc = fn(x, w, bias, l["stride"], l["pad"], b.shape(y)[:2])
                self.vals[y] = act16(acc, l["act"], l["slope"]).astype(F16)
            elif op == "disparity_head":
                w, bias = self.weights(l)
                y = l["outputs"][0]
                acc = conv_acc(x, w, bias, 1, l["kernel"] // 2, b.shape(y)[:2])
                self.vals[y] = (sigmoid16(acc) * b.disp_a + b.disp_b).astype(F16)
            elif op == "pose_head":
                w, bias = self.weights(l)
                cin = x.shape[2]
                px = x.reshape(-1, cin)
                acc = np.empty((px.shape[0], 6), dtype=F32)
                acc[...] = bias
                for ci in range(cin):
                    acc += px[:, ci:ci + 1] * w[0, 0, ci, :]
                total = np.zeros(6, dtype=F32)
                for p in range(px.shape[0]):  # raster order
                    total = total + acc[p]
                out = total / F32(px.shape[0]) * b.pose_scale
                self.vals[l["outputs"][0]] = out.astype(F16).reshape(1, 1, 6)
            elif op == "concat":
                a = self.vals[l["inputs"][0]]
                c = self.vals[l["inputs"][1]]
                self.vals[l["outputs"][0]] = np.concatenate([a, c], axis=2)
            elif op == "activation":
                self.vals[l["outputs"][0]] = act16(x, l["act"], l["slope"]).astype(F16)
            elif op == "conv_lstm":
                hs, cs, gs = l["inputs"][1:4]
                w, bias = self.weights(l)
                hprev = self.vals[hs].astype(F32)
                xin = np.concatenate([x, hprev], axis=2)
                acc = conv_acc(xin, w, bias, 1, l["kernel"] // 2, b.shape(gs)[:2])
                gates = acc.astype(F16).astype(F32)
                self.vals[gs] = gates.astype(F16)
                c = hprev.shape[2]
                gi, gj, gf, go = (gates[:, :, k * c:(k + 1) * c] for k in range(4))
                cprev = self.vals[cs].astype(F32)
                cn = cprev * sigmoid16(gf) + sigmoid16(gi) * tanh16(gj)
                self.vals[cs] = cn.astype(F16)
                self.vals[hs] = (tanh16(cn) * sigmoid16(go)).astype(F16)
            else:
                raise ValueError(op)

    def tensor_bytes(self, t):
        return np.ascontiguousarray(self.vals[t]).astype(self.b.tensors[t]["np"]).tobytes()


# ---------------------------------------------------------------- int8 (numerics.md section 4)

SIGMOID_TABLE = None  # filled from the contract's formula on first use; see sigmoid_table()


def sigmoid_table():
    """T[i] = round_half_away(sigmoid(i / 24) * 32768), clamped to 32767 (numerics.md 4.4)."""
    global SIGMOID_TABLE
    if SIGMOID_TABLE is None:
        i = np.arange(256, dtype=np.float64)
        v = 32768.0 / (1.0 + np.exp(-i / 24.0))
        SIGMOID_TABLE = np.minimum(np.floor(v + 0.5), 32767).astype(np.int64)
    return SIGMOID_TABLE


def requant(acc, m, shift):
    """(acc * M + 2^(30 - shift)) >> (31 - shift), exact (Python integers via object arrays when
    needed: int64 suffices since |acc| < 2^31 and M < 2^31)."""
    acc = np.asarray(acc, dtype=np.int64)
    m = np.asarray(m, dtype=np.int64)
    shift = np.asarray(shift, dtype=np.int64)
    r = 31 - shift
    return (acc * m + (np.int64(1) << (r - 1))) >> r


def lookup(a, step, n):
    t = sigmoid_table()
    u = a.astype(np.int64) * step
    i = u >> n
    big = i >= 255
    ic = np.minimum(i, 254)
    frac = (u >> (n - 9)) & 511
    t0, t1 = t[ic], t[ic + 1]
    v = t0 + (((t1 - t0) * frac + 256) >> 9)
    return np.where(big, t[255], v)


def sigmoid_q(q, n):
    q = q.astype(np.int64)
    s = lookup(np.abs(q), 24, n)
    return np.where(q >= 0, s, 32768 - s)


def tanh_q(q, n):
    q = q.astype(np.int64)
    t = 2 * lookup(np.abs(q), 48, n) - 32768
    return np.where(q >= 0, t, -t)


def conv_sums_int(x, zp, w, stride, pad, out_hw, transposed):
    """sum over all K x K taps and ci of x' * w (x' = zp where a tap reads no input pixel), int64,
    shape [Ho, Wo, Cout]. Integer sums are exact, so a matmul per tap is fine."""
    h, wd, cin = x.shape
    k, cout = w.shape[0], w.shape[3]
    ho, wo = out_hw
    x = x.astype(np.int64)
    w = w.astype(np.int64)
    acc = np.zeros((ho, wo, cout), dtype=np.int64)
    oy = np.arange(ho)
    ox = np.arange(wo)
    for ky in range(k):
        if transposed:
            ty = oy + pad - ky
            iy = np.where((ty >= 0) & (ty % stride == 0), ty // stride, -1)
        else:
            iy = oy * stride + ky - pad
        vy = (iy >= 0) & (iy < h)
        for kx in range(k):
            if transposed:
                tx = ox + pad - kx
                ix = np.where((tx >= 0) & (tx % stride == 0), tx // stride, -1)
            else:
                ix = ox * stride + kx - pad
            vx = (ix >= 0) & (ix < wd)
            patch = np.full((ho, wo, cin), zp, dtype=np.int64)
            yy, xx = np.meshgrid(np.where(vy)[0], np.where(vx)[0], indexing="ij")
            patch[yy, xx, :] = x[iy[yy], ix[xx], :]
            acc += patch @ w[ky, kx]
    return acc


class Int8Engine:
    def __init__(self, blob):
        self.b = blob
        for i, l in enumerate(blob.layers):
            if l["precision"] != "int8":
                raise ValueError(f"layer {i} ({l['name']}): mixed precisions are not simulated")
        self.vals = {}
        self.cell_saturations = 0
        self.reset()

    def reset(self):
        for s in self.b.states:
            self.vals[s] = np.zeros(self.b.shape(s), dtype=np.int64)

    def q(self, t):
        tt = self.b.tensors[t]
        return tt["scale"], tt["zero_point"]

    def step(self, rgb8):
        b = self.b
        s_in, zp_in = self.q(b.input)
        inv = F32(1.0) / (F32(255.0) * s_in)
        r = rgb8.astype(F32) * inv + F32(0.5)
        self.vals[b.input] = np.clip(zp_in + np.floor(r).astype(np.int64), -128, 127)
        for l in b.layers:
            op = l["op"]
            x = self.vals[l["inputs"][0]]
            _, zp_x = self.q(l["inputs"][0])
            if op == "concat":
                # Each input requantized onto the output's grid (numerics.md 4.1).
                y = l["outputs"][0]
                _, zp_y = self.q(y)
                _, zp_c = self.q(l["inputs"][1])
                tab = b.tensors[l["bias"]]["data"].reshape(2, 2).astype(np.int64)
                ya = zp_y + requant(x - zp_x, tab[0, 0], tab[0, 1])
                yc = zp_y + requant(self.vals[l["inputs"][1]] - zp_c, tab[1, 0], tab[1, 1])
                self.vals[y] = np.clip(np.concatenate([ya, yc], axis=2), -128, 127)
                continue
            if op == "activation":
                raise ValueError("no standalone activation at int8")
            w = b.tensors[l["weight"]]["data"]
            tab = b.tensors[l["bias"]]["data"].reshape(b.tensors[l["bias"]]["dims"][0], -1).astype(np.int64)
            if op in ("conv", "conv_transpose"):
                y = l["outputs"][0]
                _, zp_y = self.q(y)
                acc = tab[:, 0] + conv_sums_int(x, zp_x, w, l["stride"], l["pad"], b.shape(y)[:2], op == "conv_transpose")
                neg = (acc < 0) & (l["act"] == "leaky_relu")
                v = zp_y + np.where(neg, requant(acc, tab[:, 3], tab[:, 4]), requant(acc, tab[:, 1], tab[:, 2]))
                lo = max(zp_y, -128) if l["act"] == "relu" else -128
                self.vals[y] = np.clip(v, lo, 127)
            elif op == "disparity_head":
                y = l["outputs"][0]
                acc = tab[0, 0] + conv_sums_int(x, zp_x, w, 1, l["kernel"] // 2, b.shape(y)[:2], False)
                g = np.clip(requant(acc, tab[0, 1], tab[0, 2]), -32768, 32767)
                self.vals[y] = sigmoid_q(g, 12)
            elif op == "pose_head":
                cin = x.shape[2]
                px = x.reshape(-1, cin)
                acc = tab[:, 0] + px @ w[0, 0].astype(np.int64)
                total = acc.sum(axis=0)
                self.vals[l["outputs"][0]] = np.clip(requant(total, tab[:6, 1], tab[:6, 2]), -32768, 32767).reshape(1, 1, 6)
            elif op == "conv_lstm":
                hs, cs, gs = l["inputs"][1:4]
                _, zp_h = self.q(hs)
                hprev = self.vals[hs]
                c = hprev.shape[2]
                cx = x.shape[2]
                rows = tab[:4 * c]
                last = tab[4 * c]
                out_hw = b.shape(gs)[:2]
                sx = conv_sums_int(x, zp_x, w[:, :, :cx, :], 1, l["kernel"] // 2, out_hw, False)
                sh = conv_sums_int(hprev, zp_h, w[:, :, cx:, :], 1, l["kernel"] // 2, out_hw, False)
                gx = np.clip(requant(rows[:, 0] + sx, rows[:, 1], rows[:, 2]), -32768, 32767)
                gh = np.clip(requant(rows[:, 3] + sh, rows[:, 4], rows[:, 5]), -32768, 32767)
                g = np.clip(gx + gh, -32768, 32767)
                self.vals[gs] = g
                k = int(last[2])
                gi, gj, gf, go = (g[:, :, n * c:(n + 1) * c] for n in range(4))
                i, j, f, o = sigmoid_q(gi, 12), tanh_q(gj, 12), sigmoid_q(gf, 12), sigmoid_q(go, 12)
                cprev = self.vals[cs]
                rs = lambda v, n: (v + (1 << (n - 1))) >> n  # noqa: E731
                cn = rs(f * cprev, 15) + rs(i * j, 30 - k)
                csat = np.clip(cn, -32768, 32767)
                self.cell_saturations += int(np.count_nonzero(csat != cn))
                self.vals[cs] = csat
                p = o * tanh_q(csat, k)
                self.vals[hs] = np.clip(zp_h + requant(p, last[0], last[1]), -128, 127)
            else:
                raise ValueError(op)

    def tensor_bytes(self, t):
        return np.ascontiguousarray(self.vals[t]).astype(self.b.tensors[t]["np"]).tobytes()


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("blob")
    ap.add_argument("frames")
    ap.add_argument("out")
    ap.add_argument("--reset-at", default="", help="comma-separated frame indices where the state is zeroed")
    ap.add_argument("--version", action="version", version=VERSION)
    args = ap.parse_args(argv)
    with open(args.blob, "rb") as f:
        blob = Blob(f.read())
    frame_len = blob.height * blob.width * 3
    raw = np.fromfile(args.frames, dtype=np.uint8)
    if raw.size == 0 or raw.size % frame_len:
        raise SystemExit(f"{args.frames}: {raw.size} bytes is not a whole number of {blob.height}x{blob.width} RGB8 frames")
    resets = {int(v) for v in args.reset_at.split(",") if v}
    engine = Int8Engine(blob) if blob.layers and blob.layers[0]["precision"] == "int8" else F16Engine(blob)
    with open(args.out, "wb") as out:
        for t in range(raw.size // frame_len):
            if t in resets:
                engine.reset()
            engine.step(raw[t * frame_len:(t + 1) * frame_len].reshape(blob.height, blob.width, 3))
            for idx in [blob.disparity, blob.pose] + blob.states:
                out.write(engine.tensor_bytes(idx))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
