//! The part of the firmware run that the host repeats bit for bit (core/examples/firmware_digests.rs
//! includes this file): feeding a baked-in frame to the executor and printing the digests of every
//! output and state tensor after a step. Both sides print the same `frame` lines, so comparing the
//! firmware's output with the host's is a plain `diff` of those lines.

use core::fmt::Write;

use dsn_core::crc32::crc32;
use dsn_core::{ExecError, Executor, Model};

/// Bytes of one RGB8 frame at the model's input size.
pub fn frame_bytes(model: &Model<'_>) -> usize {
    let m = model.meta();
    m.input_height as usize * m.input_width as usize * 3
}

/// Writes frame `i` of `frames` (RGB8 frames at the model's input size, back to back) into the
/// executor's input tensor, row by row.
pub fn load_frame(exec: &mut Executor<'_, '_>, frames: &[u8], i: usize) -> Result<(), ExecError> {
    let n = frame_bytes(exec.model());
    let frame = frames.get(i * n..(i + 1) * n).ok_or(ExecError::BadInput { why: "frame index past the baked-in frames" })?;
    let row = 3 * exec.model().meta().input_width as usize;
    for (y, px) in frame.chunks_exact(row).enumerate() {
        exec.write_input_row(y, px)?;
    }
    Ok(())
}

/// Prints `frame I disparity D pose P state0 S0 state1 S1 ...`: the CRC-32 of each tensor's
/// stored bytes after step `i` (disparity, pose, then every state tensor in table order).
pub fn write_digests(out: &mut impl Write, exec: &Executor<'_, '_>, i: usize) -> Result<(), ExecError> {
    let model = exec.model();
    let meta = model.meta();
    let disparity = crc32(exec.tensor_bytes(meta.disparity_tensor as usize)?);
    let pose = crc32(exec.tensor_bytes(meta.pose_tensor as usize)?);
    let text = ExecError::Internal("formatting the report");
    write!(out, "frame {i} disparity {disparity:08x} pose {pose:08x}").map_err(|_| text)?;
    let mut k = 0;
    while let Some(t) = model.state_tensor(k) {
        write!(out, " state{k} {:08x}", crc32(exec.tensor_bytes(t)?)).map_err(|_| text)?;
        k += 1;
    }
    writeln!(out).map_err(|_| text)?;
    Ok(())
}
