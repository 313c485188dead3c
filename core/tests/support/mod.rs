//! Helpers shared by the core's integration tests and benchmarks (std only).

pub mod pool;
