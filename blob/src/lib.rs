//! dsn-blob: writes dsn blobs (format v1, docs/blob-format.md) from an intermediate graph, without
//! any ONNX machinery, so that the core's tests, the runtime's tests and the blob fuzzer build
//! blobs with the same writer as the quantizer.
//!
//! Pipeline: an [`ir::Graph`] (from `dsn_quantize::onnx_import`, or built by hand as in
//! [`micro`]) -> [`plan::plan`] (arena offsets) -> [`write::write_f32`] (bytes, verified by
//! parsing them back).
//!
//! [`layout`] names where a blob's header fields sit, for tests and fuzzers that damage blobs;
//! [`Rng`] is the seeded generator that the tests and benchmarks of every crate share.

pub mod ir;
pub mod layout;
pub mod micro;
pub mod plan;
pub mod rng;
pub mod write;

pub use rng::Rng;
pub use write::{AlignedBlob, WriteError};

/// The f16 blob of an IR graph: every layer f16, arena tensors and weights f16, biases f32.
pub fn write_f16(graph: &ir::Graph) -> Result<Vec<u8>, WriteError> {
    let plan = plan::plan_sized(graph, &|t| graph.tensors[t].shape.iter().product::<usize>() * 2);
    write::write_float(graph, &plan, dsn_core::Precision::F16)
}
