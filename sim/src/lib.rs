//! dsn-sim: a synthetic endoscope that renders RGB frames with true depth and true camera pose.
//!
//! The scene is a lumen (a colon- or throat-like tube) with folds, bends and slit-shaped
//! constrictions, optionally deforming over time, textured with procedural mucosa and vessels and
//! lit by a point light at the camera tip. Frames are rendered into caller buffers
//! ([`Simulator::render_next`]) or written to disk in the TUM RGB-D layout ([`write_sequence`])
//! and read back with [`read_sequence`].
//!
//! Conventions: camera frame as OpenCV (x right, y down, z forward); depth is z in the camera
//! frame in millimetres, 0 where invalid; poses are camera-to-world with translations in mm;
//! intrinsics are in pixels at the rendered size; RGB buffers are `[H, W, 3]` row-major u8, depth
//! buffers `[H, W]` f32. The same seed and settings give the same bytes on every machine: the
//! output path uses IEEE arithmetic and the pure-Rust `libm` crate only.

#![forbid(unsafe_code)]

mod config;
mod contact;
mod error;
mod io;
mod path;
mod pose;
mod render;
mod rng;
mod texture;
mod tube;

pub use config::{
    Intrinsics, Motion, SimConfig, Size, TubeConfig, DEFAULT_HFOV_DEG, MAX_SIDE, MIN_SIDE,
    SETTINGS_FORMAT,
};
pub use contact::{contact_sheet, default_contact_configs, depth_colormap, ContactSheet};
pub use error::SimError;
pub use io::{
    decode_depth_png, encode_depth_png, encode_rgb_png, quantised_depth_mm, read_sequence,
    write_sequence, write_sequence_with, Sequence, SequenceFrame, WriteOptions, DEPTH_UNITS_PER_MM,
    MAX_FRAMES,
};
pub use pose::Pose;
pub use render::{FrameInfo, Simulator};
pub use rng::{fnv1a64, fnv1a64_continue};
pub use tube::PERIOD_MM;
