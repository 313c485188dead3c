//! dsn-quantize: turns a one-time-step DenseSLAMNet ONNX model into a dsn blob (format v1), and
//! describes blobs. The library is what the `dsn-quantize` CLI and the test suites call.
//!
//! Pipeline: [`onnx_import::import`] (ONNX through tract-onnx to the [`ir::Graph`]) ->
//! [`plan::plan`] (arena offsets) -> [`write::write_f32`] (bytes, verified by parsing them back).
//! The IR, the planner and the writer live in [`dsn_blob`] (no tract) and are re-exported here.

pub mod calib;
pub mod data;
pub mod inspect;
pub mod int8;
pub mod micro;
pub mod onnx_import;
pub mod progress;
pub mod verify;

use std::path::Path;

pub use dsn_blob::{ir, plan, write, write_f16, AlignedBlob};

/// Output precision of a conversion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TargetPrecision {
    /// The f32 reference: weights and activations in f32.
    F32,
    /// int8 (the numeric contract's int8 rules); needs calibration data.
    Int8,
    /// f16 storage with f32 accumulation.
    F16,
}

/// Converts an ONNX file to blob bytes of `precision`. `intrinsics` overrides the model's
/// `dsn.intrinsics` metadata (fx, fy, cx, cy in pixels at the input size).
pub fn convert(onnx: &Path, precision: TargetPrecision, intrinsics: Option<[f32; 4]>) -> anyhow::Result<Vec<u8>> {
    let graph = onnx_import::import(onnx, intrinsics)?;
    match precision {
        TargetPrecision::F32 => {
            let plan = plan::plan(&graph);
            Ok(write::write_f32(&graph, &plan)?)
        }
        TargetPrecision::F16 => Ok(write_f16(&graph)?),
        TargetPrecision::Int8 => {
            anyhow::bail!("precision int8 needs calibration data: use convert_int8 (the CLI's --calib DIR)")
        }
    }
}

/// Converts an ONNX file to an int8 blob calibrated over `sequences` (RGB8 frames at the model's
/// input size, the state carried through each sequence and reset before it).
pub fn convert_int8(onnx: &Path, intrinsics: Option<[f32; 4]>, sequences: &[int8::Sequence]) -> anyhow::Result<Vec<u8>> {
    let graph = onnx_import::import(onnx, intrinsics)?;
    int8::write_int8_blob(&graph, sequences)
}

/// Writes one RGB8 frame `[H, W, 3]` at the model's input size into `exec`'s input and runs one
/// step (the state carried from the previous one).
pub fn step_rgb8(exec: &mut dsn_core::Executor<'_, '_>, rgb8: &[u8]) -> anyhow::Result<()> {
    let w = exec.model().meta().input_width as usize;
    for (y, row) in rgb8.chunks_exact(3 * w).enumerate() {
        exec.write_input_row(y, row).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    exec.run().map_err(|e| anyhow::anyhow!("{e}"))
}

/// Writes `bytes` to `path` through a temporary file in the same folder, so a failure leaves no
/// partial file behind.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
