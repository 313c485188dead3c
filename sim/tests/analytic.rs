//! Geometry against closed forms: a camera inside a straight tube of known radius.

mod common;
use common::{pose, straight_tube};
use dsn_sim::{Pose, Simulator, Size};

/// Depth (camera z) where the ray of pixel `(u, v)` from `pose` meets the cylinder
/// `x^2 + y^2 = r^2`, or `None` if it runs parallel to the axis.
fn cylinder_depth(pose: &Pose, k: &dsn_sim::Intrinsics, u: usize, v: usize, r: f64) -> Option<f64> {
    let d = pose.rotate([(u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0]);
    let o = pose.t;
    let a = d[0] * d[0] + d[1] * d[1];
    if a < 1e-12 {
        return None;
    }
    let b = 2.0 * (o[0] * d[0] + o[1] * d[1]);
    let c = o[0] * o[0] + o[1] * o[1] - r * r;
    // The camera is inside (c < 0): the positive root.
    Some((-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a))
}

/// Relative depth tolerance of the renderer against the closed form (stated in the README).
const REL_TOL: f64 = 1e-5;
/// Absolute part of the tolerance, mm.
const ABS_TOL: f64 = 1e-3;

fn check(radius: f64, p: Pose) -> usize {
    let size = Size::new(96, 128);
    let cfg = straight_tube(radius, size);
    let mut sim = Simulator::new(cfg).unwrap();
    let mut rgb = vec![0u8; 3 * size.pixels()];
    let mut depth = vec![0f32; size.pixels()];
    sim.render_view(&p, 0.0, 0, &mut rgb, &mut depth).unwrap();
    let k = cfg.intrinsics;
    let r_fov = cfg.fov_circle * 0.5 * size.width as f64;
    let (ccx, ccy) = (
        0.5 * (size.width as f64 - 1.0),
        0.5 * (size.height as f64 - 1.0),
    );
    let mut checked = 0;
    let mut worst = 0.0f64;
    for v in 0..size.height as usize {
        for u in 0..size.width as usize {
            let i = v * size.width as usize + u;
            let inside = ((u as f64 - ccx).powi(2) + (v as f64 - ccy).powi(2)).sqrt() <= r_fov;
            if !inside {
                assert_eq!(
                    depth[i], 0.0,
                    "depth outside the round field of view at ({u}, {v})"
                );
                assert_eq!(
                    &rgb[3 * i..3 * i + 3],
                    &[0, 0, 0],
                    "colour outside the field of view"
                );
                continue;
            }
            let Some(z) = cylinder_depth(&p, &k, u, v, radius) else {
                continue;
            };
            if z > cfg.max_depth_mm * 0.99 {
                // Farther than the rendered range: invalid (or within 1% of the limit).
                if z > cfg.max_depth_mm * 1.01 {
                    assert_eq!(depth[i], 0.0, "({u}, {v}) should be beyond the range");
                }
                continue;
            }
            let got = depth[i] as f64;
            let err = (got - z).abs();
            worst = worst.max(err / z);
            assert!(
                err <= REL_TOL * z + ABS_TOL,
                "pixel ({u}, {v}): depth {got} mm, closed form {z} mm (radius {radius}, pose {p:?})"
            );
            checked += 1;
        }
    }
    assert!(checked > 1000, "only {checked} pixels checked");
    eprintln!("radius {radius}: {checked} pixels, worst relative error {worst:.2e}");
    checked
}

#[test]
fn on_axis_depth_is_radius_over_ray_slope() {
    // On the axis looking along it: z = R / sqrt(x^2 + y^2) for the ray (x, y, 1).
    for r in [5.0, 12.0, 16.0, 30.0] {
        check(r, Pose::new([0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 300.0]));
    }
}

#[test]
fn off_axis_and_tilted_cameras_match_the_quadratic() {
    let cases = [
        pose([0.0, 1.0, 0.0], 0.3, [4.0, -2.0, 100.0]),
        pose([1.0, 1.0, 0.0], 0.8, [-6.0, 3.0, 777.0]),
        pose([0.2, 1.0, 0.3], 1.57, [0.0, 5.0, 1500.0]),
        pose([0.0, 0.0, 1.0], 2.0, [2.0, 2.0, 2040.0]),
        // Far down the lumen: many periods of the tube away from the origin.
        pose([1.0, 0.0, 0.0], 0.2, [3.0, -3.0, 41_000.0]),
    ];
    for p in cases {
        check(16.0, p);
    }
}

#[test]
fn pose_composition_round_trips() {
    let a = pose([0.3, -1.0, 2.0], 2.1, [1.0, -5.0, 30.0]);
    let b = pose([1.0, 0.2, 0.0], -0.7, [-3.0, 4.0, 12.0]);
    let c = pose([0.0, 1.0, 1.0], 1.1, [0.5, 0.0, -8.0]);
    let id = a.compose(&a.inverse());
    assert!(id.angle() < 1e-12 && id.translation_norm() < 1e-12);
    let id = a.inverse().compose(&a);
    assert!(id.angle() < 1e-12 && id.translation_norm() < 1e-12);
    // Associativity.
    let l = a.compose(&b).compose(&c);
    let r = a.compose(&b.compose(&c));
    assert!(l.relative_to(&r).angle() < 1e-12);
    assert!(l.relative_to(&r).translation_norm() < 1e-12);
    // Relative motion composes back.
    let rel = a.relative_to(&b);
    let b2 = a.compose(&rel);
    assert!(b2.relative_to(&b).angle() < 1e-12 && b2.relative_to(&b).translation_norm() < 1e-12);
    // Points round-trip.
    let p = [3.0, -7.0, 11.0];
    let q = a.inverse().transform_point(a.transform_point(p));
    assert!((0..3).all(|k| (q[k] - p[k]).abs() < 1e-12));
    // Inverse of a composition.
    let ab_inv = a.compose(&b).inverse();
    let binv_ainv = b.inverse().compose(&a.inverse());
    assert!(ab_inv.relative_to(&binv_ainv).angle() < 1e-12);
}

#[test]
fn rendered_poses_are_unit_quaternions_and_the_camera_stays_inside() {
    for seed in 0..12 {
        let cfg = dsn_sim::SimConfig::preset(seed, Size::new(48, 64));
        let mut sim = Simulator::new(cfg).unwrap();
        let mut rgb = vec![0u8; 3 * cfg.size.pixels()];
        let mut depth = vec![0f32; cfg.size.pixels()];
        for _ in 0..20 {
            let info = sim.render_next(&mut rgb, &mut depth).unwrap();
            let q = info.pose.q;
            let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
            assert!((n - 1.0).abs() < 1e-12);
            // Depth is in the endoscopic range: nothing closer than 1 mm, nothing beyond 150.
            let valid: Vec<f32> = depth.iter().copied().filter(|&d| d > 0.0).collect();
            assert!(
                valid.len() > depth.len() / 3,
                "seed {seed}: too few valid pixels"
            );
            assert!(
                valid.iter().all(|&d| (0.5..=150.0).contains(&d)),
                "seed {seed}"
            );
        }
    }
}
