//! dsn-board: the Linux program that runs on an endoscope processing box.
//!
//! A frame flows: capture ([`capture`]) -> a one-slot mailbox where the newest frame wins
//! ([`mailbox`]) -> the per-frame work behind [`processor::FrameProcessor`] -> display
//! ([`display`]) and sinks ([`sinks`]), with telemetry as JSON lines ([`telemetry`]). The threads
//! are started by [`app::run`]. Every `unsafe` block (ioctls, mappings, `poll`, signal
//! dispositions) is in [`sys`]; the rest of the crate denies unsafe code.


pub mod app;
pub mod capture;
pub mod config;
pub mod ctl;
pub mod decimation;
pub mod display;
pub mod frame;
pub mod mailbox;
pub mod processor;
pub mod record;
pub mod score;
pub mod runtime_processor;
pub mod seq;
pub mod signals;
pub mod sinks;
pub mod stats;
#[allow(unsafe_code)]
pub mod sys;
pub mod telemetry;
pub mod v4l2_abi;
