"""Export one time step of DenseSLAMNet to ONNX.

Inputs: ``image`` [1, 3, 192, 256] (RGB in [0, 1]; 96 x 128 for the micro preset, model.INPUT_SIZES) and, for every ConvLSTM cell k, ``lstm{k}_h`` and
``lstm{k}_c``. Outputs: ``disparity`` [1, 1, 192, 256] (1/mm), ``pose`` [1, 6] (rad, mm) and
``lstm{k}_h_out`` / ``lstm{k}_c_out``, each pairing with the input of the same stem.

    python reference/export.py --preset edge --seed 1 -o tests/data/edge.onnx [--checkpoint ckpt.pt]

Without a checkpoint the model is initialised from the seed (model.init_weights), so the same seed gives
the same weights. The export metadata records the preset, seed and this script's version.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import onnx
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import model as M  # noqa: E402

EXPORT_VERSION = "3"
OPSET = 17


def export(net: M.DenseSLAMNet, out: Path, meta: dict[str, str]) -> None:
    net.eval()
    h, w = M.input_geometry(net.preset)[0]
    image = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(0))
    state = net.zero_state(1, h, w)
    n_cells = len(state) // 2
    input_names = ["image"]
    output_names = ["disparity", "pose"]
    for k in range(n_cells):
        input_names += [f"lstm{k}_h", f"lstm{k}_c"]
        output_names += [f"lstm{k}_h_out", f"lstm{k}_c_out"]
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(
        net,
        (image, *state),
        str(out),
        input_names=input_names,
        output_names=output_names,
        opset_version=OPSET,
        do_constant_folding=True,
        dynamo=False,
    )
    proto = onnx.load(str(out))
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto)
    onnx.save(proto, str(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", choices=sorted(M.PRESETS), default="edge")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--checkpoint", type=Path, help="a state_dict saved by train.py")
    ap.add_argument("--no-lstm", action="store_true", help="CNN-SINGLE: plain convs instead of cells")
    ap.add_argument("--pose-from", choices=M.POSE_FROM, default="lstm",
                    help="the pose head without a checkpoint (a checkpoint's own is used otherwise)")
    ap.add_argument("--max-stride", type=int, default=1,
                    help="the largest frame stride the checkpoint was trained on (train.py --stride's largest); "
                         "written as dsn.max_stride, how far a board may decimate its camera")
    ap.add_argument("--fps", type=float, default=30.0, help="frame rate of the training videos (dsn-sim renders 30)")
    ap.add_argument("-o", "--out", type=Path, required=True)
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    weights = torch.load(args.checkpoint, map_location="cpu") if args.checkpoint else None
    pose_from = M.pose_from_weights(weights) if weights is not None else args.pose_from
    levels = (M.lstm_levels_from_weights(weights) if weights is not None else ()) or M.LSTM_LEVELS
    net = M.DenseSLAMNet(args.preset, lstm=not args.no_lstm, pose_from=pose_from, lstm_levels=levels)
    if weights is not None:
        net.load_state_dict(weights)
    else:
        M.init_weights(net, args.seed)
    (h, w), intrinsics = M.input_geometry(args.preset)
    params, macs = M.count(net, h, w)
    meta = {
        "dsn.preset": args.preset,
        "dsn.seed": str(args.seed),
        "dsn.export_version": EXPORT_VERSION,
        "dsn.weights": str(args.checkpoint) if args.checkpoint else "random-init",
        "dsn.disp_a": repr(M.DISP_A),
        "dsn.disp_b": repr(M.DISP_B),
        "dsn.pose_scale": ",".join(repr(v) for v in M.POSE_SCALE),
        "dsn.intrinsics": ",".join(repr(v) for v in intrinsics),
        "dsn.pose_from": pose_from,
        "dsn.lstm_levels": ",".join(str(v) for v in levels),
        "dsn.frame_interval_us": str(round(1e6 / args.fps)),
        "dsn.max_stride": str(args.max_stride),
        "dsn.params": str(params),
        "dsn.macs": str(macs),
    }
    export(net, args.out, meta)
    print(f"{args.out}: preset {args.preset}, {params} parameters, {macs / 1e9:.3f} GMAC/frame")


if __name__ == "__main__":
    main()
