//! The intermediate form between ONNX and the blob: the core's layers with float weights, in
//! execution order, over named activation tensors with known `[H, W, C]` shapes.

use dsn_core::{Activation, Op};

/// What an IR tensor is for; decides its region and its pinning in the arena plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TensorRole {
    /// The network input `[H, W, 3]`.
    Input,
    /// ConvLSTM state (h or c), persistent across frames.
    State,
    /// An intermediate activation.
    Activation,
    /// A ConvLSTM's gate workspace `[H, W, 4C]`.
    Gates,
    /// The disparity output `[H, W, 1]`.
    Disparity,
    /// The pose output `[1, 1, 6]`.
    Pose,
}

/// An activation tensor.
#[derive(Clone, Debug)]
pub struct IrTensor {
    /// Its ONNX value name (state tensors carry the ONNX input's name, e.g. `lstm0_h`).
    pub name: String,
    /// `[H, W, C]`.
    pub shape: [usize; 3],
    /// What it is for.
    pub role: TensorRole,
}

/// Float weights of a layer: `[K, K, Cin, Cout]` and `[Cout]`.
#[derive(Clone, Debug)]
pub struct IrWeights {
    /// Kernel size.
    pub kernel: usize,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// `[K, K, Cin, Cout]`, row-major.
    pub weight: Vec<f32>,
    /// `[Cout]`.
    pub bias: Vec<f32>,
}

/// One layer in execution order. Slot meanings follow [`dsn_core::Op`].
#[derive(Clone, Debug)]
pub struct IrLayer {
    /// The ONNX node it came from (the first node of a fused pattern).
    pub name: String,
    /// The core op.
    pub op: Op,
    /// Fused activation.
    pub act: Activation,
    /// Stride (1 or 2; 0 where not applicable).
    pub stride: usize,
    /// Padding top/left.
    pub pad: usize,
    /// Input tensor indices into [`Graph::tensors`].
    pub inputs: Vec<usize>,
    /// Output tensor indices.
    pub outputs: Vec<usize>,
    /// Weights, for ops that have them.
    pub weights: Option<IrWeights>,
}

/// A whole model in IR form. `Default` is the empty graph (no tensors, every index 0, zero
/// affines and intrinsics, timing not stated), to be filled by a builder.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    /// Activation and state tensors.
    pub tensors: Vec<IrTensor>,
    /// Layers in execution order.
    pub layers: Vec<IrLayer>,
    /// Index of the input tensor.
    pub input: usize,
    /// Index of the disparity output.
    pub disparity: usize,
    /// Index of the pose output.
    pub pose: usize,
    /// State tensors in order h0, c0, h1, c1, ...
    pub states: Vec<usize>,
    /// Disparity affine a, b (1/mm).
    pub disp_ab: (f32, f32),
    /// Pose scale per component.
    pub pose_scale: [f32; 6],
    /// Training camera intrinsics at the input size: fx, fy, cx, cy (pixels).
    pub intrinsics: [f32; 4],
    /// The training videos' frame spacing, microseconds (`dsn.frame_interval_us`; 0 = not stated).
    pub frame_interval_us: u32,
    /// The largest frame stride trained on (`dsn.max_stride`; 0 = not stated).
    pub max_stride: u16,
}

impl Graph {
    /// Adds a tensor and returns its index.
    pub fn add_tensor(&mut self, name: &str, shape: [usize; 3], role: TensorRole) -> usize {
        self.tensors.push(IrTensor { name: name.to_string(), shape, role });
        self.tensors.len() - 1
    }
}
