"""The paper's ablation (its Table 5) at equal budgets: CNN-SINGLE, CNN-STACK and DenseSLAMNet, several
seeds each, scored on the test split, summarised over seeds and compared per sequence.

Every run trains with one recipe (``RECIPE`` plus what follows ``--``), the same number of steps and
the same batch; only ``--variant`` and ``--seed`` differ. Runs live in ``ROOT/VARIANT-sSEED`` and
resume from their checkpoint, so a campaign longer than a session is the same command again.

    python reference/ablation.py train  --data ../dsn-data --root ../dsn-runs/ablation --steps 4000 [--jobs 2]
    python reference/ablation.py score  --data ../dsn-data --root ../dsn-runs/ablation --steps 4000
    python reference/ablation.py report --root ../dsn-runs/ablation [--json docs/training/ablation.json]
    python reference/ablation.py --check      # the statistics on numbers worked out by hand (numpy only)

``score`` evaluates each finished run's last weights (``weights.pt`` at ``--steps``: equal budget, no
checkpoint picked by validation) with evaluate.py's protocols and writes ``ROOT/VARIANT-sSEED/test.json``.
``report`` reads those files (numpy only) and prints, per variant, the mean and sample standard
deviation over seeds of each figure, and for DenseSLAMNet against each other variant:

* **seeds**: the margin ``mean(other) - mean(dsn)`` of paper-protocol sc-inv (log10) and whether it
  exceeds two standard deviations, taking the larger of the two variants' seed deviations (the
  issue's criterion, read conservatively);
* **paired per sequence**: for each test sequence the mean over seeds of each variant's paper sc-inv,
  the differences ``other - dsn``: their mean and standard deviation, the paired t statistic
  (``mean / (sd / sqrt(n))``, n - 1 degrees of freedom), how many sequences DenseSLAMNet wins, and the
  two-sided sign-test p-value of that count.

Positive margins mean DenseSLAMNet has the lower (better) error.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
VARIANTS = ("dsn", "single", "stack")
LABELS = {"dsn": "DenseSLAMNet", "single": "CNN-SINGLE", "stack": "CNN-STACK"}
#: The campaign's recipe (docs/results.md, campaign 2's fourth run) for every variant.
RECIPE = ["--preset", "tiny", "--batch", "2", "--threads", "1", "--lr", "5e-4", "--val-every", "500",
          "--lstm-levels", "1,2,3", "--stride", "1,2,3", "--pose-weight", "5", "--no-bf16"]
#: Figures summarised over seeds: (path in an evaluate.py result, label).
FIGURES = [(("paper", "sc_inv"), "paper sc-inv"), (("paper", "abs_rel"), "paper abs-rel"),
           (("sequence", "sc_inv"), "sequence sc-inv"), (("sequence", "abs_rel"), "sequence abs-rel"),
           (("pose", "rpe_t_mm"), "RPE t mm"), (("pose", "rpe_r_deg"), "RPE r deg"), (("pose", "ate_mm"), "ATE mm")]


def run_dir(root: Path, variant: str, seed: int) -> Path:
    return root / f"{variant}-s{seed}"


def parse_list(text: str, cast=str) -> list:
    return [cast(v) for v in text.split(",") if v]


# ---------------------------------------------------------------- statistics (numpy only)

def mean_sd(values) -> tuple[float, float]:
    """Mean and sample standard deviation (n - 1; 0 for a single value)."""
    v = np.asarray(values, dtype=np.float64)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def sign_test_p(wins: int, n: int) -> float:
    """Two-sided exact sign test: the probability of a split at least as uneven as ``wins`` of ``n``
    under a fair coin."""
    k = max(wins, n - wins)
    tail = sum(math.comb(n, i) for i in range(k, n + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def seed_comparison(dsn: list[float], other: list[float]) -> dict:
    """The seeds criterion: margin of the means (other - dsn) against two seed deviations. With fewer
    than two seeds of either variant there is no deviation to compare with: ``sd``,
    ``margin_in_sd`` and ``passes`` are None (undecided, not a pass)."""
    m_d, s_d = mean_sd(dsn)
    m_o, s_o = mean_sd(other)
    margin = m_o - m_d
    if min(len(dsn), len(other)) < 2:
        return {"margin": margin, "sd": None, "margin_in_sd": None, "passes": None}
    sd = max(s_d, s_o)
    return {"margin": margin, "sd": sd, "margin_in_sd": margin / sd if sd > 0 else math.copysign(math.inf, margin),
            "passes": bool(margin > 2.0 * sd)}


def paired_comparison(dsn_by_seq: dict, other_by_seq: dict) -> dict:
    """Per sequence (the keys both share): the mean-over-seeds differences other - dsn."""
    names = sorted(set(dsn_by_seq) & set(other_by_seq))
    diff = np.array([np.mean(other_by_seq[n]) - np.mean(dsn_by_seq[n]) for n in names], dtype=np.float64)
    m, s = mean_sd(diff)
    n = len(diff)
    t = m / (s / math.sqrt(n)) if s > 0 and n > 1 else float("inf") * np.sign(m)
    wins = int((diff > 0).sum())
    return {"sequences": n, "mean_diff": m, "sd_diff": s, "t": float(t), "dof": n - 1, "dsn_wins": wins,
            "sign_p": sign_test_p(wins, n), "per_sequence": dict(zip(names, diff.tolist()))}


def summarise(results: dict) -> dict:
    """``results``: {variant: {seed: evaluate.py result of that run}} -> the report as a dict."""
    out = {"variants": {}, "comparisons": {}}
    for variant, runs in results.items():
        row = {"seeds": sorted(runs)}
        for path, label in FIGURES:
            vals = [get(r, path) for r in runs.values()]
            if all(v is not None for v in vals):
                row[label] = mean_sd(vals)
        if all("sequence_state_reset_every_frame" in r for r in runs.values()):
            row["sequence abs-rel, state reset every frame"] = mean_sd(
                [r["sequence_state_reset_every_frame"]["abs_rel"] for r in runs.values()])
        out["variants"][variant] = row
    if "dsn" in results:
        dsn = results["dsn"]
        for other in (v for v in results if v != "dsn"):
            runs = results[other]
            out["comparisons"][other] = {
                "seeds": seed_comparison([r["paper"]["sc_inv"] for r in dsn.values()],
                                         [r["paper"]["sc_inv"] for r in runs.values()]),
                "paired": paired_comparison(per_sequence(dsn, "paper_sc_inv"), per_sequence(runs, "paper_sc_inv")),
            }
    return out


def get(result: dict, path):
    for k in path:
        if not isinstance(result, dict) or k not in result:
            return None
        result = result[k]
    return result


def per_sequence(runs: dict, key: str) -> dict:
    """{sequence: [value per seed]} of one per-sequence figure over a variant's runs."""
    out: dict = {}
    for r in runs.values():
        for name, row in r["per_sequence"].items():
            out.setdefault(name, []).append(row[key])
    return out


def markdown(summary: dict) -> str:
    lines = []
    labels = [label for _, label in FIGURES] + ["sequence abs-rel, state reset every frame"]
    present = [lab for lab in labels if any(lab in row for row in summary["variants"].values())]
    lines.append("| model | seeds | " + " | ".join(present) + " |")
    lines.append("| --- | --- | " + " | ".join("---" for _ in present) + " |")
    for variant, row in summary["variants"].items():
        cells = [f"{row[lab][0]:.4f} ± {row[lab][1]:.4f}" if lab in row else "-" for lab in present]
        lines.append(f"| {LABELS.get(variant, variant)} | {len(row['seeds'])} | " + " | ".join(cells) + " |")
    if summary["comparisons"]:
        lines.append("")
        lines.append("| DenseSLAMNet against | sc-inv margin (seeds) | margin / sd | > 2 sd | "
                     "paired mean diff ± sd | t (dof) | sequences won | sign-test p |")
        lines.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for other, c in summary["comparisons"].items():
            s, p = c["seeds"], c["paired"]
            verdict = "needs 2 seeds" if s["passes"] is None else ("yes" if s["passes"] else "no")
            ratio = "-" if s["passes"] is None else f"{s['margin_in_sd']:.2f}"
            lines.append(f"| {LABELS.get(other, other)} | {s['margin']:+.4f} | {ratio} | "
                         f"{verdict} | {p['mean_diff']:+.4f} ± {p['sd_diff']:.4f} | "
                         f"{p['t']:.2f} ({p['dof']}) | {p['dsn_wins']} of {p['sequences']} | {p['sign_p']:.3f} |")
    return "\n".join(lines)


def self_check() -> None:
    """The statistics against numbers worked out by hand."""
    m, s = mean_sd([0.030, 0.032, 0.034])
    assert abs(m - 0.032) < 1e-12 and abs(s - 0.002) < 1e-12, (m, s)
    c = seed_comparison([0.030, 0.032, 0.034], [0.040, 0.041, 0.042])
    assert abs(c["margin"] - 0.009) < 1e-12 and abs(c["sd"] - 0.002) < 1e-12 and c["passes"], c
    assert not seed_comparison([0.030, 0.032, 0.034], [0.033, 0.034, 0.035])["passes"]
    one = seed_comparison([0.030], [0.040, 0.041])
    assert one["passes"] is None and one["sd"] is None and abs(one["margin"] - 0.0105) < 1e-12, one
    # Sequences a, b, c: dsn (two seeds) means 1, 2, 3; other means 2, 4, 6 -> diffs 1, 2, 3.
    p = paired_comparison({"a": [0.5, 1.5], "b": [2.0, 2.0], "c": [3.0, 3.0]}, {"a": [2.0], "b": [4.0], "c": [5.0, 7.0]})
    assert p["sequences"] == 3 and abs(p["mean_diff"] - 2.0) < 1e-12 and abs(p["sd_diff"] - 1.0) < 1e-12, p
    assert abs(p["t"] - 2.0 * math.sqrt(3.0)) < 1e-9 and p["dof"] == 2 and p["dsn_wins"] == 3, p
    assert abs(p["sign_p"] - 0.25) < 1e-12, p
    assert abs(sign_test_p(5, 10) - 1.0) < 1e-12 and abs(sign_test_p(0, 4) - 0.125) < 1e-12
    assert abs(sign_test_p(9, 10) - 22 / 1024) < 1e-12
    fake = lambda sc, seqs: {"paper": {"sc_inv": sc, "abs_rel": 2 * sc}, "per_sequence":  # noqa: E731
                             {n: {"paper_sc_inv": v} for n, v in seqs.items()}}
    summ = summarise({"dsn": {1: fake(0.030, {"a": 0.03}), 2: fake(0.034, {"a": 0.04})},
                      "single": {1: fake(0.041, {"a": 0.05}), 2: fake(0.041, {"a": 0.05})}})
    assert abs(summ["variants"]["dsn"]["paper abs-rel"][0] - 0.064) < 1e-12
    assert summ["comparisons"]["single"]["seeds"]["passes"]  # 0.009 > 2 * 0.00283
    assert abs(summ["comparisons"]["single"]["paired"]["mean_diff"] - 0.015) < 1e-12
    assert "| CNN-SINGLE | 2 |" in markdown(summ)
    print("ablation statistics: self-check passed")


# ---------------------------------------------------------------- training and scoring (torch)

def checkpoint_info(run: Path) -> tuple[int, dict]:
    """The step of a run's checkpoint and the train.py arguments it was written with ((0, {}) when
    there is none)."""
    ck = run / "ckpt.pt"
    if not ck.exists():
        return 0, {}
    import torch

    c = torch.load(ck, map_location="cpu", weights_only=False)
    return int(c["step"]), dict(c.get("args", {}))


def finished_step(run: Path) -> int:
    """The step of a run's checkpoint (0 when there is none)."""
    return checkpoint_info(run)[0]


def train(args, extra: list[str]) -> None:
    todo = []
    for seed in parse_list(args.seeds, int):
        for variant in parse_list(args.variants):
            out = run_dir(args.root, variant, seed)
            step = finished_step(out)
            if step >= args.steps:
                print(f"{out.name}: done ({step} steps)", flush=True)
                continue
            cmd = [sys.executable, str(HERE / "train.py"), "--variant", variant, "--seed", str(seed),
                   "--data", str(args.data), "--out", str(out), "--steps", str(args.steps), *RECIPE, *extra]
            todo.append((out, cmd))
    running: list = []
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    while (todo or running) and not stop:
        while todo and len(running) < args.jobs:
            out, cmd = todo.pop(0)
            out.mkdir(parents=True, exist_ok=True)
            log = open(out / "train.log", "a")
            print(f"{out.name}: {' '.join(cmd)}", flush=True)
            running.append((out, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), log))
        time.sleep(5)
        for item in list(running):
            out, proc, log = item
            if proc.poll() is not None:
                log.close()
                running.remove(item)
                print(f"{out.name}: exited {proc.returncode} at step {finished_step(out)}", flush=True)
                if proc.returncode != 0:
                    stop.append(1)
    for out, proc, log in running:  # SIGTERM: every training writes its checkpoint and stops
        proc.terminate()
    for out, proc, log in running:
        proc.wait()
        log.close()
        print(f"{out.name}: stopped at step {finished_step(out)}", flush=True)


def score(args) -> None:
    sys.path.insert(0, str(HERE))
    import data as D
    import evaluate as E
    import torch

    torch.set_num_threads(args.threads)
    seqs = D.load_split(args.data, "test", False)
    base = args.root / "baselines.json"
    if not base.exists():
        # The yardsticks of every table: a constant depth (the training median) with zero motion, and
        # the zero-motion and mean-step (oracle) pose baselines, on the same test frames.
        train_seqs = D.load_split(args.data, "train", True)
        med = float(np.median(np.concatenate([1.0 / s.depth[::10][s.depth[::10] > 0] for s in train_seqs])))
        base.parent.mkdir(parents=True, exist_ok=True)
        base.write_text(json.dumps({"constant": E.constant_baseline(seqs, med), "pose": E.baselines(seqs)}, indent=1))
    for seed in parse_list(args.seeds, int):
        for variant in parse_list(args.variants):
            out = run_dir(args.root, variant, seed)
            step, targs = checkpoint_info(out)
            dest = out / "test.json"
            if step < args.steps:
                print(f"{out.name}: at step {step} of {args.steps}, not scored", flush=True)
                continue
            if dest.exists() and json.loads(dest.read_text()).get("step") == step:
                print(f"{out.name}: scored already", flush=True)
                continue
            levels = [int(v) for v in targs["lstm_levels"].split(",")]
            net = E.load_net(targs["preset"], variant, out / "weights.pt", levels)
            result = {"step": step, **E.evaluate(net, variant, seqs)}
            dest.write_text(json.dumps(result, indent=1))
            print(f"{out.name}: paper sc-inv {result['paper']['sc_inv']:.4f} abs-rel {result['paper']['abs_rel']:.4f}",
                  flush=True)


def report(args) -> None:
    results: dict = {}
    for path in sorted(args.root.glob("*-s*/test.json")):
        variant, seed = path.parent.name.rsplit("-s", 1)
        results.setdefault(variant, {})[int(seed)] = json.loads(path.read_text())
    if not results:
        raise SystemExit(f"no scored runs under {args.root} (run `score` first)")
    steps = {r["step"] for runs in results.values() for r in runs.values()}
    if len(steps) != 1:
        raise SystemExit(f"the runs were scored at different steps {sorted(steps)}: not an equal budget")
    order = {v: i for i, v in enumerate(VARIANTS)}
    summary = summarise(dict(sorted(results.items(), key=lambda kv: order.get(kv[0], 99))))
    summary["steps"] = steps.pop()
    print(f"{summary['steps']} steps per run; mean ± sample sd over seeds; test split, 192x256")
    print(markdown(summary))
    base = args.root / "baselines.json"
    if base.exists():
        b = json.loads(base.read_text())
        summary["baselines"] = b
        c = b["constant"]
        print(f"\nYardsticks on the same frames: constant median depth paper sc-inv {c['paper']['sc_inv']:.4f}, "
              f"abs-rel {c['paper']['abs_rel']:.4f}; " + "; ".join(
                  f"{name.replace('_', ' ')} RPE {v['rpe_t_mm']:.3f} mm {v['rpe_r_deg']:.3f} deg ATE {v['ate_mm']:.2f} mm"
                  for name, v in b["pose"].items()))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=1))


def main() -> None:
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1 :]
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="test the statistics on hand-worked numbers and exit")
    sub = ap.add_subparsers(dest="cmd")
    for name in ("train", "score", "report"):
        p = sub.add_parser(name)
        p.add_argument("--root", type=Path, required=True, help="folder of the runs (ROOT/VARIANT-sSEED)")
        if name != "report":
            p.add_argument("--data", type=Path, required=True)
            p.add_argument("--steps", type=int, required=True, help="the budget of every run")
            p.add_argument("--seeds", default="1,2,3")
            p.add_argument("--variants", default=",".join(VARIANTS))
        if name == "train":
            p.add_argument("--jobs", type=int, default=2, help="trainings at once (one thread each)")
        if name == "score":
            p.add_argument("--threads", type=int, default=1)
        if name == "report":
            p.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if args.check:
        self_check()
    elif args.cmd == "train":
        train(args, extra)
    elif args.cmd == "score":
        score(args)
    elif args.cmd == "report":
        report(args)
    else:
        ap.error("a command (train, score, report) or --check")


if __name__ == "__main__":
    main()
