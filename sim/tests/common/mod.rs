//! Helpers shared by the integration tests.
#![allow(dead_code)]

use dsn_sim::{Motion, Pose, SimConfig, Size};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};

static N: AtomicU32 = AtomicU32::new(0);

/// A fresh, not yet existing path under the system temp folder.
pub fn scratch(name: &str) -> PathBuf {
    let k = N.fetch_add(1, Ordering::Relaxed);
    let base = std::env::temp_dir().join(format!("dsn-sim-test-{}-{k}", std::process::id()));
    std::fs::create_dir_all(&base).unwrap();
    base.join(name)
}

/// Settings whose lumen is a straight tube of radius `r` mm around the z axis.
pub fn straight_tube(r: f64, size: Size) -> SimConfig {
    let mut c = SimConfig::new(1, size);
    c.tube.mean_radius_mm = r;
    c.tube.radius_variation = 0.0;
    c.tube.fold_depth = 0.0;
    c.tube.bend_mm = 0.0;
    c.tube.constriction = false;
    c.noise = 0.0;
    c.motion = Motion::Smooth;
    c
}

/// Pose from a rotation about `axis` by `angle` rad and a translation in mm.
pub fn pose(axis: [f64; 3], angle: f64, t: [f64; 3]) -> Pose {
    let r = Pose::from_axis_angle(axis, angle);
    Pose::new(r.q, t)
}
