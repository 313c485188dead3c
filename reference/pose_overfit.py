"""A check of the pose gradient path: fit the pose of one fixed training batch (pose loss only).

If the network can drive the pose error of a single batch towards zero, the loss, the targets, the
state handling and the pose head pass gradients correctly, and a model that predicts constant pose
after training is short of motion features, not broken.

    python reference/pose_overfit.py --data ../dsn-data [--preset tiny] [--steps 300] [--no-bf16]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import data as D  # noqa: E402
import model as M  # noqa: E402
import train as T  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--preset", choices=sorted(M.PRESETS), default="tiny")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--no-bf16", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    seqs = D.load_split(args.data, "train")[:8]
    rng = np.random.default_rng(0)
    img, gd, valid, gp, reset, has = T.Windows(seqs, 10, "dsn", rng, T.CROP).sample(2)
    net = T.make_model(args.preset, "dsn")
    M.init_weights(net, 1)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    print("target rotation std (rad)", gp[..., :3][has].std(0).numpy().round(5))
    for it in range(args.steps + 1):
        d, p = T.run_window(net, "dsn", img, not args.no_bf16, reset)
        terms = T.frame_losses(d.flatten(0, 1), p.flatten(0, 1), gd.flatten(0, 1), valid.flatten(0, 1), gp.flatten(0, 1),
                               has.flatten(0, 1))
        loss = T.WEIGHTS["rot"] * terms["rot"] + T.WEIGHTS["trans"] * terms["trans"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        if it % 50 == 0:
            print(f"step {it}: mean rotation error {float(terms['rot'].detach()):.5f} rad, "
                  f"translation {float(terms['trans'].detach()) * T.TRANS_UNIT_MM:.4f} mm")


if __name__ == "__main__":
    main()
