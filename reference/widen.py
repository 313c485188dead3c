"""Widen trained weights to a preset twice as wide (tiny -> edge, edge -> ...), keeping the function.

Every width of ``edge`` is twice that of ``tiny`` (model.PRESETS, and the full-resolution stage's
``max(w0 // 2, 4)``), so a trained tiny network can start an edge training as Net2WiderNet does (Chen,
Goodfellow, Shlens, "Net2Net", ICLR 2016): each channel of every hidden tensor becomes two adjacent
copies (new channel k is old channel k // 2), and every weight that reads a widened tensor is split
over the two copies so that their sum is the old weight. The wide network then computes the narrow
one's disparity, pose and (duplicated) ConvLSTM state, up to float rounding.

Interleaved copies (k -> k // 2) compose with the network's concatenations (``[x, h]`` of a cell, the
decoder's ``[up, skip]``, the pose branch) and with the cell's gate split (i, j, f, o) without any
per-layer bookkeeping: the concatenation of two interleaved tensors is the interleaved
concatenation. The only tensor that is not widened is the image (3 channels), which the first conv
and the last merge read.

The split is not half and half: copy 2j reads ``w * (1/2 + e)`` and copy 2j+1 ``w * (1/2 - e)``, with
``e`` uniform in ``[-noise, noise]`` per weight. The sum stays ``w`` (the function is unchanged), but
the two copies now feed the next layer differently, so their gradients differ and training can pull
them apart; an exact half split would keep them identical for ever.

    python3 reference/widen.py --weights runs/c7/.../weights.pt --from tiny --to edge --out edge-init.pt \
        --data ../dsn-data2 --check

``--check`` runs both networks over the first validation window of every validation sequence and
fails unless the disparity and pose agree within 1e-4 (relative to their magnitude).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import model as M  # noqa: E402
import train as T  # noqa: E402


def channel_map(new: int, old: int, image_tail: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """For one channel axis: the old index each new channel copies, and whether it is a widened copy.

    ``new == 2 * old``: interleaved copies. ``new == old``: unchanged (the image, a head's outputs).
    ``image_tail`` channels at the end that are the image (the last merge reads ``[x, image]``)."""
    if new == old:
        return torch.arange(new), torch.zeros(new, dtype=torch.bool)
    hidden_old, hidden_new = old - image_tail, new - image_tail
    if hidden_new != 2 * hidden_old:
        raise ValueError(f"cannot widen a channel axis of {old} to {new} (image tail {image_tail})")
    idx = torch.cat([torch.arange(hidden_new) // 2, hidden_old + torch.arange(image_tail)])
    widened = torch.cat([torch.ones(hidden_new, dtype=torch.bool), torch.zeros(image_tail, dtype=torch.bool)])
    return idx, widened


def split_factors(widened: torch.Tensor, shape_rest: tuple[int, ...], out: int, noise: float,
                  gen: torch.Generator) -> torch.Tensor:
    """[out, in, *rest] factors: 1 for a channel that is not widened; 1/2 + e and 1/2 - e for the two
    copies 2j, 2j+1 of a widened one (e per weight, uniform in [-noise, noise])."""
    n_in = widened.numel()
    f = torch.ones((out, n_in, *shape_rest))
    w_idx = torch.nonzero(widened).flatten()
    pairs = w_idx.view(-1, 2)
    e = (torch.rand((out, pairs.shape[0], *shape_rest), generator=gen) * 2 - 1) * noise
    f[:, pairs[:, 0]] = 0.5 + e
    f[:, pairs[:, 1]] = 0.5 - e
    return f


def widen_state_dict(narrow: dict, wide_model: M.DenseSLAMNet, noise: float, seed: int) -> dict:
    """The wide model's state_dict computed from a narrow one's (module docs)."""
    gen = torch.Generator().manual_seed(seed)
    wide = wide_model.state_dict()
    last_merge = f"merge.{len(wide_model.merge) - 1}."
    out = {}
    for name, target in wide.items():
        if name not in narrow:
            raise KeyError(f"{name}: in the wide model but not in the narrow weights")
        src = narrow[name]
        if src.dim() != target.dim():
            raise ValueError(f"{name}: {tuple(src.shape)} cannot become {tuple(target.shape)}")
        if name == "pose_scale" or src.dim() == 0:
            out[name] = src.clone()
            continue
        transposed = name.startswith("up.")  # ConvTranspose2d weight: [in, out, kh, kw]
        if src.dim() == 1:  # a bias: one output axis
            idx, _ = channel_map(target.shape[0], src.shape[0])
            out[name] = src[idx].clone()
            continue
        w = src.transpose(0, 1) if transposed else src  # now [out, in, kh, kw]
        tail = 3 if name.startswith(last_merge) else 0
        t_shape = target.transpose(0, 1).shape if transposed else target.shape
        o_idx, _ = channel_map(t_shape[0], w.shape[0])
        i_idx, i_wide = channel_map(t_shape[1], w.shape[1], tail)
        new = w[o_idx][:, i_idx] * split_factors(i_wide, tuple(w.shape[2:]), t_shape[0], noise, gen)
        new = new.transpose(0, 1) if transposed else new
        assert new.shape == target.shape, (name, new.shape, target.shape)
        out[name] = new.contiguous()
    extra = set(narrow) - set(wide)
    if extra:
        raise KeyError(f"narrow weights have entries the wide model lacks: {sorted(extra)[:4]}")
    return out


@torch.no_grad()
def check(narrow_net, wide_net, data: Path, window: int, tol: float = 1e-4) -> float:
    """Worst relative difference of disparity and pose over the first window of each validation sequence."""
    import data as D
    import evaluate as E

    worst = 0.0
    for s in D.load_split(data, "val", M.is_half(narrow_net.preset)):
        img = E.window_input(s, 0, window, "dsn")
        d_n, p_n = T.run_window(narrow_net, "dsn", img, False)
        d_w, p_w = T.run_window(wide_net, "dsn", img, False)
        rd = float((d_w - d_n).abs().max() / d_n.abs().max())
        rp = float((p_w - p_n).abs().max() / p_n.abs().max().clamp_min(1e-6))
        worst = max(worst, rd, rp)
    if worst > tol:
        raise SystemExit(f"widened network differs: worst relative difference {worst:.3g} > {tol}")
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", type=Path, required=True, help="the narrow network's state_dict (weights.pt)")
    ap.add_argument("--from", dest="src", default="tiny")
    ap.add_argument("--to", dest="dst", default="edge")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--noise", type=float, default=0.2, help="split asymmetry e (module docs)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--data", type=Path, help="with --check: a data root with a val split")
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--window", type=int, default=10)
    args = ap.parse_args()

    narrow = torch.load(args.weights, map_location="cpu")
    if M.pose_from_weights(narrow) != "lstm":
        raise SystemExit("only the lstm pose branch (the default) is supported")
    levels = M.lstm_levels_from_weights(narrow)
    if len(levels) != 3:
        raise SystemExit(f"{args.weights}: not a DenseSLAMNet (cells at {levels})")
    narrow_net = M.DenseSLAMNet(args.src, lstm_levels=levels)
    narrow_net.load_state_dict(narrow)
    wide_net = M.DenseSLAMNet(args.dst, lstm_levels=levels)
    wide_net.load_state_dict(widen_state_dict(narrow, wide_net, args.noise, args.seed))
    narrow_net.eval()
    wide_net.eval()
    params = sum(p.numel() for p in wide_net.parameters())
    if args.check:
        if args.data is None:
            raise SystemExit("--check needs --data")
        worst = check(narrow_net, wide_net, args.data, args.window)
        print(f"check: worst relative difference of disparity and pose {worst:.2e} (tolerance 1e-4)")
    torch.save(wide_net.state_dict(), args.out)
    print(f"{args.src} -> {args.dst}: {params} parameters, cells at levels {levels}, written {args.out}")


if __name__ == "__main__":
    main()
