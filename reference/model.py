"""DenseSLAMNet: a DispNet-style U-Net with ConvLSTM cells, one frame per step.

The network takes one RGB frame (N, 3, H, W) with values in [0, 1] plus the ConvLSTM state of the
previous frame, and returns
  * disparity (N, 1, H, W) in 1/mm: sigmoid(x) * DISP_A + DISP_B, so depth_mm = 1 / disparity;
  * pose (N, 6): rx, ry, rz (radians, R = Rz @ Ry @ Rx) and tx, ty, tz (mm): the pose of the current
    camera expressed in the previous camera's frame (OpenCV axes: x right, y down, z forward);
  * the new state, one (h, c) pair per ConvLSTM cell.

Shape (see the repo's docs/model.md and shared DESIGN section 2): six encoder levels as in DispNet
(down to 1/64), each a stride-2 conv and a stride-1 block. Kernel sizes are the paper's: "The kernel
size for all convolution layers is 3, except for the first two convolution layers, which are 7 and 5":
the first conv (level 1's stride-2 conv) is 7x7, the second (level 1's stride-1 conv) 5x5, every other
conv 3x3, ConvLSTM gate convs included. Three blocks are ConvLSTM cells (``LSTM_LEVELS``); by
default those of levels 2, 3 and 4 (1/4, 1/8, 1/16 resolution), the placement every shipped model is
trained with: the paper does not say where its three cells sit, and of the two placements trained
side by side (docs/results.md, campaign 2: cells at 1/4..1/16 against 1/8..1/32) this one ended with
the lower translation error and was the one the later runs continued. There the features still
resolve the tissue's texture, so the state can carry where it was in the previous frame, and the
state stays small enough for the arena's persistent region; the 1/32 block and the 1/64 bottleneck
are plain convs. The decoder goes back up with stride-2
transposed convs (kernel 3), cropped to the skip's size, a concat with the skip and a 3x3 conv; the
last skip is the input image itself.

Pose (``pose_from``): ``"bottleneck"`` is a 1x1 conv to 6 channels on the bottleneck, a spatial mean and
a fixed per-component scale. ``"lstm"`` (the default) is a branch that sees the outputs of the two
deeper cells directly (1/8 and 1/16 with the default placement): the shallower cell's h goes down by
a stride-2 3x3 conv and is concatenated with the deeper cell's h, stride-2 3x3 convs bring that to
1/64, it is concatenated with the bottleneck, and two 3x3 convs precede the same 1x1 head. A
deviation from the paper (which does not say where its pose is regressed from). Every shipped model
has it; that it beats the bottleneck head at an equal budget is not measured yet (docs/results.md).
Every conv is followed by LeakyReLU(0.1) except the two heads. No BatchNorm anywhere, so the export
needs no folding.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

#: Channel widths of the six encoder levels for each preset.
PRESETS: dict[str, list[int]] = {
    "paper": [32, 64, 128, 256, 512, 512],
    "edge": [16, 32, 64, 128, 128, 128],
    "tiny": [8, 16, 32, 64, 64, 64],
    # For microcontrollers (the firmware example, firmware/): a quarter of tiny's parameters, run at
    # half its input size (INPUT_SIZES).
    "micro": [4, 8, 16, 32, 32, 32],
}
#: Kernel sizes of the first two convs (level 1's stride-2 and stride-1 convs); every other is 3x3.
FIRST_KERNELS = (7, 5)
#: Encoder levels (0-based) whose stride-1 block is a ConvLSTM cell: 1/4, 1/8, 1/16 (the module
#: docstring says why). Weights carry their own placement (``lstm_levels_from_weights``).
LSTM_LEVELS = (1, 2, 3)
#: Where pose is regressed from: "lstm" (a branch that sees the cells' outputs) or "bottleneck".
POSE_FROM = ("lstm", "bottleneck")
#: LeakyReLU negative slope used after every conv but the heads.
LEAKY_SLOPE = 0.1
#: Disparity affine: disparity = sigmoid(x) * DISP_A + DISP_B, in 1/mm (depth 3.3 mm .. 200 mm).
DISP_A = 0.3
DISP_B = 0.005
#: Pose output scale per component: rotation (rad) then translation (mm).
POSE_SCALE = [0.01, 0.01, 0.01, 1.0, 1.0, 1.0]
#: Input size (rows, columns) of every preset.
INPUT_SIZE = (192, 256)
#: Pinhole intrinsics of the training camera at INPUT_SIZE, pixels: fx, fy, cx, cy, OpenCV convention
#: (pixel centres at integer coordinates, so the centre of a 256 x 192 image is (127.5, 95.5)).
#: fx = 128 gives a 90 degree horizontal field of view.
INTRINSICS = (128.0, 128.0, 127.5, 95.5)
#: Presets whose input differs from INPUT_SIZE / INTRINSICS: (rows, columns) and fx, fy, cx, cy. micro
#: sees the training camera's whole 90 degree view at half the size (data.halve's 2 x 2 means, so
#: f / 2 and (c + 0.5) / 2 - 0.5).
INPUT_SIZES: dict[str, tuple[tuple[int, int], tuple[float, float, float, float]]] = {
    "micro": ((96, 128), (64.0, 64.0, 63.5, 47.5)),
}


def input_geometry(preset: str) -> tuple[tuple[int, int], tuple[float, float, float, float]]:
    """The input size (rows, columns) and pinhole intrinsics (fx, fy, cx, cy, pixels) of a preset."""
    return INPUT_SIZES.get(preset, (INPUT_SIZE, INTRINSICS))


def is_half(preset: str) -> bool:
    """Whether a preset runs on data.halve's half-size frames instead of the full 192 x 256."""
    return input_geometry(preset)[0] != INPUT_SIZE


def conv(cin: int, cout: int, k: int, stride: int) -> nn.Conv2d:
    """A conv with 'same' padding (k // 2)."""
    return nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2)


class ConvLSTMCell(nn.Module):
    """ConvLSTM cell, gate order i, j, f, o; the forget bias 1.0 is folded into the f bias.

    g = conv([x, h]); c' = c * sigmoid(f) + sigmoid(i) * tanh(j); h' = tanh(c') * sigmoid(o).
    """

    def __init__(self, channels: int, k: int):
        super().__init__()
        self.channels = channels
        self.gates = conv(2 * channels, 4 * channels, k, 1)

    def forward(self, x, h, c):
        g = self.gates(torch.cat([x, h], dim=1))
        i, j, f, o = torch.split(g, self.channels, dim=1)
        c_new = c * torch.sigmoid(f) + torch.sigmoid(i) * torch.tanh(j)
        h_new = torch.tanh(c_new) * torch.sigmoid(o)
        return h_new, c_new


class DenseSLAMNet(nn.Module):
    """The one-time-step network. ``lstm`` False gives CNN-SINGLE (plain convs instead of cells)."""

    def __init__(self, preset: str = "edge", in_channels: int = 3, lstm: bool = True, pose_from: str = "lstm",
                 lstm_levels: tuple[int, int, int] = LSTM_LEVELS):
        super().__init__()
        widths = PRESETS[preset]
        if pose_from not in POSE_FROM:
            raise ValueError(f"pose_from must be one of {POSE_FROM}, got {pose_from!r}")
        if len(lstm_levels) != 3 or not all(0 <= lv < len(widths) - 1 for lv in lstm_levels):
            raise ValueError(f"lstm_levels must be three encoder levels below the bottleneck, got {lstm_levels}")
        self.preset = preset
        self.widths = widths
        self.lstm = lstm
        self.pose_from = pose_from
        self.lstm_levels = tuple(lstm_levels)
        self.down = nn.ModuleList()
        self.block = nn.ModuleList()
        cin = in_channels
        for level, w in enumerate(widths):
            k_down, k_block = FIRST_KERNELS if level == 0 else (3, 3)
            self.down.append(conv(cin, w, k_down, 2))
            if lstm and level in self.lstm_levels:
                self.block.append(ConvLSTMCell(w, 3))
            else:
                self.block.append(conv(w, w, k_block, 1))
            cin = w
        # Decoder: levels 5 .. 0 take the skip of the same encoder level; the last stage goes to full
        # resolution with the image as its skip.
        self.up = nn.ModuleList()
        self.merge = nn.ModuleList()
        cin = widths[-1]
        for level in range(len(widths) - 2, -1, -1):
            w = widths[level]
            self.up.append(nn.ConvTranspose2d(cin, w, 3, stride=2, padding=1, output_padding=1))
            self.merge.append(conv(2 * w, w, 3, 1))
            cin = w
        w_full = max(widths[0] // 2, 4)
        self.up.append(nn.ConvTranspose2d(cin, w_full, 3, stride=2, padding=1, output_padding=1))
        self.merge.append(conv(w_full + in_channels, w_full, 3, 1))
        self.disp = conv(w_full, 1, 3, 1)
        if pose_from == "lstm":
            # The two deeper cells' outputs: the shallower one down by a stride-2 conv, concatenated
            # with the deeper, then stride-2 convs to the bottleneck's resolution.
            lv1, lv2 = self.lstm_levels[1], self.lstm_levels[2]
            a, b, c = widths[lv1], widths[lv2], widths[-1]
            self.pose_a = conv(a, b, 3, 2)  # level lv1 -> lv2 (one level apart)
            self.pose_b = nn.ModuleList([conv(2 * b if i == 0 else c, c, 3, 2) for i in range(len(widths) - 1 - lv2)])
            self.pose_c = conv(2 * c, c, 3, 1)  # [bottleneck, pose_b]
            self.pose_d = conv(c, c, 3, 1)
        self.pose = nn.Conv2d(widths[-1], 6, 1)
        self.register_buffer("pose_scale", torch.tensor(POSE_SCALE).view(1, 6))

    def state_shapes(self, height: int = INPUT_SIZE[0], width: int = INPUT_SIZE[1]):
        """Shapes (C, H, W) of each cell's h (and c) for an input of height x width."""
        shapes = []
        h, w = height, width
        for level, c in enumerate(self.widths):
            h, w = (h + 1) // 2, (w + 1) // 2
            if self.lstm and level in self.lstm_levels:
                shapes.append((c, h, w))
        return shapes

    def zero_state(self, batch: int = 1, height: int = INPUT_SIZE[0], width: int = INPUT_SIZE[1]):
        """A zero state: a flat list h0, c0, h1, c1, ..."""
        state = []
        for c, h, w in self.state_shapes(height, width):
            state += [torch.zeros(batch, c, h, w), torch.zeros(batch, c, h, w)]
        return state

    def forward(self, image, *state):
        act = lambda t: F.leaky_relu(t, LEAKY_SLOPE)  # noqa: E731
        x = image
        skips = []
        new_state = []
        cell = 0
        for level in range(len(self.widths)):
            x = act(self.down[level](x))
            blk = self.block[level]
            if isinstance(blk, ConvLSTMCell):
                h, c = blk(x, state[2 * cell], state[2 * cell + 1])
                new_state += [h, c]
                cell += 1
                x = h
            else:
                x = act(blk(x))
            skips.append(x)
        bottleneck = x
        if self.pose_from == "lstm":
            mid, deep = skips[self.lstm_levels[1]], skips[self.lstm_levels[2]]
            # A stride-2 3x3 conv with padding 1 gives ceil(H / 2) x ceil(W / 2), the encoder's own
            # sizes, so no crop is needed at any input size.
            pb = torch.cat([deep, act(self.pose_a(mid))], dim=1)
            for down in self.pose_b:
                pb = act(down(pb))
            pose_feat = act(self.pose_d(act(self.pose_c(torch.cat([bottleneck, pb], dim=1)))))
        else:
            pose_feat = bottleneck
        targets = skips[-2::-1] + [image]
        for up, merge, skip in zip(self.up, self.merge, targets):
            x = act(up(x))
            x = x[:, :, : skip.shape[2], : skip.shape[3]]
            x = act(merge(torch.cat([x, skip], dim=1)))
        disparity = torch.sigmoid(self.disp(x)) * DISP_A + DISP_B
        pose = self.pose(pose_feat).mean(dim=(2, 3)) * self.pose_scale
        return (disparity, pose, *new_state)


def pose_from_weights(state_dict) -> str:
    """The ``pose_from`` a state_dict was trained with (the lstm branch has pose_a .. pose_d)."""
    return "lstm" if "pose_a.weight" in state_dict else "bottleneck"


def lstm_levels_from_weights(state_dict) -> tuple[int, ...]:
    """The encoder levels whose blocks are ConvLSTM cells in a state_dict (empty for CNN-SINGLE)."""
    return tuple(sorted({int(k.split(".")[1]) for k in state_dict if k.startswith("block.") and ".gates." in k}))


def init_weights(model: nn.Module, seed: int) -> None:
    """Seeded He initialisation for LeakyReLU, biases small; forget-gate bias +1.0."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                w = m.weight
                fan_in = w.shape[1] * w.shape[2] * w.shape[3]
                if isinstance(m, nn.ConvTranspose2d):
                    # Each output sees about a quarter of the taps at stride 2.
                    fan_in = w.shape[0] * w.shape[2] * w.shape[3] / 4
                std = (2.0 / (1 + LEAKY_SLOPE**2) / fan_in) ** 0.5
                w.copy_(torch.randn(w.shape, generator=gen) * std)
                m.bias.copy_((torch.rand(m.bias.shape, generator=gen) - 0.5) * 0.1)
        for m in model.modules():
            if isinstance(m, ConvLSTMCell):
                m.gates.bias[2 * m.channels : 3 * m.channels] += 1.0
        # Heads: modest outputs so random models give varied, unsaturated disparity and pose.
        model.disp.weight.mul_(0.5)
        model.pose.weight.mul_(0.5)


def count(model: DenseSLAMNet, height: int = INPUT_SIZE[0], width: int = INPUT_SIZE[1]):
    """(parameters, multiply-accumulates of one step) for an input of height x width."""
    params = sum(p.numel() for p in model.parameters())
    macs = 0
    hooks = []

    def hook(m, inp, out):
        nonlocal macs
        if isinstance(m, nn.Conv2d):
            macs += out.numel() * m.in_channels * m.kernel_size[0] * m.kernel_size[1]
        elif isinstance(m, nn.ConvTranspose2d):
            macs += inp[0].numel() * m.out_channels * m.kernel_size[0] * m.kernel_size[1]

    for m in model.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            hooks.append(m.register_forward_hook(hook))
    with torch.no_grad():
        model(torch.zeros(1, 3, height, width), *model.zero_state(1, height, width))
    for h in hooks:
        h.remove()
    return params, macs
