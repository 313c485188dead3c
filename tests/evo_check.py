#!/usr/bin/env python3
"""A board recording read by evo, the trajectory tool the SLAM field uses, agrees with dsn's own figures.

Records a simulated sequence with `dsn-board sim --record`, scores it with `dsn-board score` (dsn's
ATE and RPE, computed from the recording's files), runs `evo_ape tum` and `evo_rpe tum` on the same
`groundtruth.txt` and `trajectory.txt`, and requires each pair of figures to agree within 1e-3
relative. Exit status 0 when they do, 1 (with the figures) when not.

    python tests/evo_check.py --board target/release/dsn-board [--evo-bin DIR] [--seed 2]

The seed is one whose simulated motion has no cut, so the recording is one segment (evo reads a
TUM file as one trajectory; dsn-board's `# reset` lines are comments to it).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def evo_rmse(cmd: list[str]) -> float:
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    m = re.search(r"^\s*rmse\s+([0-9.eE+-]+)\s*$", out, re.M)
    if not m:
        raise SystemExit(f"no rmse in the output of {' '.join(cmd)}:\n{out}")
    return float(m.group(1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--board", type=Path, required=True, help="the dsn-board binary")
    ap.add_argument("--evo-bin", type=Path, help="folder of evo_ape and evo_rpe (default: on PATH)")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--length", type=int, default=60)
    ap.add_argument("--tolerance", type=float, default=1e-3, help="relative")
    args = ap.parse_args()
    evo = lambda name: str(args.evo_bin / name) if args.evo_bin else (shutil.which(name) or name)  # noqa: E731

    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "rec"
        subprocess.run([str(args.board), "sim", "--seed", str(args.seed), "--length", str(args.length),
                        "--record", str(rec), "--sink", "none", "--telemetry", str(Path(tmp) / "t.jsonl")],
                       check=True, capture_output=True)
        resets = sum(1 for line in (rec / "trajectory.txt").read_text().splitlines() if line.strip() == "# reset")
        if resets != 1:
            raise SystemExit(f"seed {args.seed}: the recording has {resets} segments; the check needs one")
        dsn = json.loads(subprocess.run([str(args.board), "score", str(rec), "--json"], check=True,
                                        capture_output=True, text=True).stdout)
        gt, est = str(rec / "groundtruth.txt"), str(rec / "trajectory.txt")
        pairs = [
            ("ATE (rigid, mm)", dsn["ate_rigid_mm"], evo_rmse([evo("evo_ape"), "tum", gt, est, "-a"])),
            ("ATE (similarity, mm)", dsn["ate_sim3_mm"], evo_rmse([evo("evo_ape"), "tum", gt, est, "-as"])),
            ("RPE translation (mm)", dsn["rpe_trans_rmse_mm"],
             evo_rmse([evo("evo_rpe"), "tum", gt, est, "-r", "trans_part", "--delta", "1", "--delta_unit", "f"])),
            ("RPE rotation (deg)", dsn["rpe_rot_rmse_deg"],
             evo_rmse([evo("evo_rpe"), "tum", gt, est, "-r", "angle_deg", "--delta", "1", "--delta_unit", "f"])),
        ]
    bad = 0
    for name, ours, theirs in pairs:
        rel = abs(ours - theirs) / max(abs(theirs), 1e-12)
        ok = rel <= args.tolerance
        bad += not ok
        print(f"{'ok ' if ok else 'BAD'} {name}: dsn {ours:.6f}, evo {theirs:.6f}, relative difference {rel:.2e}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
