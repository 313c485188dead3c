//! `dsn_runtime::metrics` against `reference/metrics.py`, without Python: the fixture
//! `tests/data/metrics_fixture.json` holds seeded inputs (float32-exact depth maps with invalid
//! pixels, a pose sequence with a cut) and the Python results at full precision; every metric the
//! runtime computes must agree within 1e-6 relative.
//!
//! Regenerate the fixture after a change of definition (both sides change together):
//! `python reference/metrics.py --fixture tests/data/metrics_fixture.json`; CI checks that numpy
//! still reproduces it: `python reference/metrics.py --check tests/data/metrics_fixture.json`.

use dsn_runtime::metrics::{
    depth_metrics, mean_step, pose_baselines, pose_metrics, DepthMetrics, DepthMetricsMean,
    PoseMetrics, ScInvByRange, DEFAULT_RANGE_EDGES_MM,
};
use dsn_runtime::Pose;
use serde_json::Value;

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/data/metrics_fixture.json"
);
const TOL: f64 = 1e-6;

fn fixture() -> Value {
    let text = std::fs::read_to_string(FIXTURE).expect("tests/data/metrics_fixture.json");
    serde_json::from_str(&text).expect("fixture JSON")
}

/// A JSON number, or null for NaN / infinity / empty (the fixture's convention).
fn num(v: &Value) -> Option<f64> {
    match v {
        Value::Null => None,
        v => Some(v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))),
    }
}

/// A float32 array; null = NaN.
fn f32s(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| num(x).map_or(f32::NAN, |x| x as f32))
        .collect()
}

/// 4x4 matrices (nested lists) as f32 poses: the fixture's values are f32-exact.
fn poses(v: &Value) -> Vec<Pose> {
    v.as_array()
        .expect("array of 4x4")
        .iter()
        .map(|m| {
            let rows: Vec<Vec<f32>> = m.as_array().unwrap().iter().map(f32s).collect();
            assert_eq!(rows[3], [0.0, 0.0, 0.0, 1.0]);
            Pose {
                r: core::array::from_fn(|i| core::array::from_fn(|j| rows[i][j])),
                t: core::array::from_fn(|i| rows[i][3]),
            }
        })
        .collect()
}

struct Check {
    failures: Vec<String>,
    compared: usize,
    worst: (f64, String),
}

impl Check {
    fn new() -> Self {
        Check {
            failures: vec![],
            compared: 0,
            worst: (0.0, String::new()),
        }
    }

    fn close(&mut self, what: &str, rust: f64, python: f64) {
        self.compared += 1;
        let rel = (rust - python).abs() / python.abs().max(rust.abs()).max(1e-12);
        if rel > self.worst.0 {
            self.worst = (rel, what.to_string());
        }
        if rel.is_nan() || rel > TOL {
            self.failures
                .push(format!("{what}: rust {rust:e}, python {python:e}"));
        }
    }

    fn opt(&mut self, what: &str, rust: Option<f64>, python: &Value) {
        match (rust, num(python)) {
            (Some(r), Some(p)) => self.close(what, r, p),
            (None, None) => self.compared += 1,
            (r, p) => self
                .failures
                .push(format!("{what}: rust {r:?}, python {p:?}")),
        }
    }

    fn eq(&mut self, what: &str, rust: usize, python: &Value) {
        self.compared += 1;
        if Some(rust as u64) != python.as_u64() {
            self.failures
                .push(format!("{what}: rust {rust}, python {python}"));
        }
    }

    fn depth(&mut self, what: &str, m: &DepthMetrics, py: &Value) {
        let fields = [
            ("sc_inv", m.sc_inv),
            ("abs_rel", m.abs_rel),
            ("abs_inv", m.abs_inv),
            ("sq_rel", m.sq_rel),
            ("rmse", m.rmse),
            ("rmse_log", m.rmse_log),
            ("log10", m.log10),
            ("sc_inv_ln", m.sc_inv_ln),
            ("rmse_log_ln", m.rmse_log_ln),
        ];
        for (k, v) in fields {
            self.close(&format!("{what}.{k}"), v, num(&py[k]).expect(k));
        }
    }

    fn pose(&mut self, what: &str, m: &PoseMetrics, py: &Value) {
        self.close(
            &format!("{what}.rpe_t_mm"),
            m.rpe_t_mm,
            num(&py["rpe_t_mm"]).unwrap(),
        );
        self.close(
            &format!("{what}.rpe_r_deg"),
            m.rpe_r_deg,
            num(&py["rpe_r_deg"]).unwrap(),
        );
        self.close(
            &format!("{what}.ate_mm"),
            m.ate_mm,
            num(&py["ate_mm"]).unwrap(),
        );
        for (k, c) in ["corr_rx", "corr_ry", "corr_rz"].iter().zip(m.corr) {
            self.opt(&format!("{what}.{k}"), c, &py[k]);
        }
        self.eq(&format!("{what}.frames"), m.frames, &py["frames"]);
    }

    fn finish(self, least: usize) {
        println!(
            "{} metrics compared, worst relative difference {:e} ({})",
            self.compared, self.worst.0, self.worst.1
        );
        assert!(
            self.failures.is_empty(),
            "{} of {} metrics differ from reference/metrics.py by more than {TOL:e} relative:\n{}",
            self.failures.len(),
            self.compared,
            self.failures.join("\n")
        );
        assert!(
            self.compared >= least,
            "only {} metrics compared",
            self.compared
        );
    }
}

#[test]
fn depth_metrics_match_python() {
    let fx = fixture();
    let depth = &fx["depth"];
    let images = depth["images"].as_array().unwrap();
    let per_image = depth["per_image"].as_array().unwrap();
    assert_eq!(images.len(), per_image.len());
    assert!(images.len() >= 3);
    // The runtime's default bins are the Python's.
    let edges: Vec<f32> = f32s(&depth["range_edges_mm"])
        .into_iter()
        .map(|e| if e.is_nan() { f32::INFINITY } else { e })
        .collect();
    assert_eq!(edges, DEFAULT_RANGE_EDGES_MM);

    let mut c = Check::new();
    let mut mean = DepthMetricsMean::default();
    let mut ranges = ScInvByRange::new(&DEFAULT_RANGE_EDGES_MM).unwrap();
    for (i, (im, py)) in images.iter().zip(per_image).enumerate() {
        let (pred, truth) = (f32s(&im["pred_mm"]), f32s(&im["true_mm"]));
        let hw = im["height"].as_u64().unwrap() * im["width"].as_u64().unwrap();
        assert_eq!(pred.len() as u64, hw);
        let m = depth_metrics(&pred, &truth, None).unwrap();
        c.depth(&format!("image {i}"), &m, py);
        c.eq(&format!("image {i}.count"), m.count, &py["count"]);
        mean.add(&m);
        ranges.add(&pred, &truth, None).unwrap();
    }
    c.depth("mean", &mean.mean().unwrap(), &depth["mean"]);
    let py_ranges = depth["sc_inv_by_range"].as_array().unwrap();
    let r = ranges.result();
    assert_eq!(r.len(), py_ranges.len());
    for (b, py) in r.iter().zip(py_ranges) {
        let what = format!("sc_inv_by_range [{}, {})", b.lo_mm, b.hi_mm);
        assert_eq!(num(&py["lo_mm"]), Some(f64::from(b.lo_mm)), "{what}");
        c.opt(&what, b.sc_inv, &py["sc_inv"]);
        c.eq(&format!("{what}.count"), b.count, &py["count"]);
        // Every bin is filled: the fixture spans 2 to 200 mm.
        assert!(b.count > 0, "{what} empty");
    }
    c.finish(3 * 10 + 9 + 5 * 2);
}

#[test]
fn pose_metrics_match_python() {
    let fx = fixture();
    let pose = &fx["pose"];
    let gt = poses(&pose["gt"]);
    let pred = poses(&pose["pred_rel"]);
    let no_target: Vec<bool> = pose["no_target"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_bool().unwrap())
        .collect();
    assert_eq!((gt.len(), pred.len()), (no_target.len(), no_target.len()));
    // The fixture has a cut after frame 0 (else it would not test the exclusion).
    assert!(no_target[1..].iter().any(|&b| b));

    let mut c = Check::new();
    let m = pose_metrics(&pred, &gt, Some(&no_target)).unwrap();
    c.pose("model", &m, &pose["model"]);
    let step = mean_step(&gt, Some(&no_target)).unwrap();
    for (k, (r, p)) in step
        .iter()
        .zip(pose["mean_step_motion"].as_array().unwrap())
        .enumerate()
    {
        c.close(&format!("mean_step_motion[{k}]"), *r, num(p).unwrap());
    }
    let b = pose_baselines(&gt, Some(&no_target)).unwrap();
    c.pose("zero_motion", &b.zero_motion, &pose["zero_motion"]);
    c.pose("mean_step", &b.mean_step, &pose["mean_step"]);
    c.finish(3 * 7 + 6);
}
