"""Training curves from train.py's log.csv files: the weighted loss terms and the validation metrics.

    python reference/plot_curves.py --run LABEL=RUN_DIR [--run ...] -o docs/training/curves.png
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path: Path):
    rows = list(csv.DictReader(open(path)))
    return {k: [float(r[k]) for r in rows] for k in rows[0]} if rows else {}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="append", required=True, help="LABEL=RUN_DIR")
    ap.add_argument("-o", "--out", type=Path, required=True)
    ap.add_argument("--title", default="")
    args = ap.parse_args()
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.6))
    for spec in args.run:
        label, run = spec.split("=", 1)
        log = read(Path(run) / "log.csv")
        if not log:
            continue
        s = log["step"]
        axes[0].plot(s, log["loss"], label=label, alpha=0.8)
        axes[1].plot(s, log["disp"], label=f"{label} 500*L1", alpha=0.8)
        axes[1].plot(s, [v / 100 for v in log["grad"]], "--", label=f"{label} 1000*grad/100", alpha=0.6)
        axes[2].plot(s, log["rot"], label=f"{label} 500*rot", alpha=0.8)
        axes[2].plot(s, log["trans"], "--", label=f"{label} 100*trans", alpha=0.6)
        vs = [(a, b, c) for a, b, c in zip(s, log["val_abs_rel"], log["val_sc_inv"]) if b == b]
        if vs:
            axes[3].plot([v[0] for v in vs], [v[1] for v in vs], marker="o", label=f"{label} abs-rel")
            axes[3].plot([v[0] for v in vs], [v[2] for v in vs], marker="x", ls="--", label=f"{label} sc-inv")
    titles = ["total training loss", "depth terms (weighted)", "pose terms (weighted)", "validation (last of 10 frames)"]
    for ax, t in zip(axes, titles):
        ax.set_title(t)
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_yscale("log")
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
