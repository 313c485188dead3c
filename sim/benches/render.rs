//! Rendering speed: milliseconds per 192x256 frame (RGB + depth + pose), single thread.
//!
//! Run with `cargo bench -p dsn-sim --bench render`. Prints the median, 10th and 90th percentile
//! over 200 frames after 20 warm-up frames, for a rigid and a deforming sequence.

use dsn_sim::{Motion, SimConfig, Simulator, Size};
use std::time::Instant;

/// CPU time this thread has run, in nanoseconds (Linux `schedstat`), so that the figure does not
/// depend on other processes sharing the machine.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn bench(name: &str, cfg: SimConfig, frames: usize) {
    let mut sim = Simulator::new(cfg).expect("valid settings");
    let n = cfg.size.pixels();
    let mut rgb = vec![0u8; 3 * n];
    let mut depth = vec![0f32; n];
    for _ in 0..20 {
        sim.render_next(&mut rgb, &mut depth).expect("render");
    }
    let mut ms: Vec<f64> = Vec::with_capacity(frames);
    let mut check = 0u64;
    let cpu0 = thread_cpu_ns();
    let wall0 = Instant::now();
    for _ in 0..frames {
        let t0 = Instant::now();
        sim.render_next(&mut rgb, &mut depth).expect("render");
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
        check = check.wrapping_add(rgb[3 * n / 2 + 1] as u64);
    }
    let wall = wall0.elapsed().as_secs_f64() * 1e3 / frames as f64;
    let cpu = match (cpu0, thread_cpu_ns()) {
        (Some(a), Some(b)) => format!("{:.2}", (b - a) as f64 * 1e-6 / frames as f64),
        _ => "n/a".into(),
    };
    ms.sort_by(|a, b| a.total_cmp(b));
    let q = |f: f64| ms[((ms.len() - 1) as f64 * f).round() as usize];
    println!(
        "{name:<22} {}: median {:.2} ms/frame wall (p10 {:.2}, p90 {:.2}); mean {wall:.2} wall, {cpu} CPU; {frames} frames [{check}]",
        cfg.size,
        q(0.5),
        q(0.1),
        q(0.9)
    );
}

fn main() {
    // DSN_SIM_BENCH_FRAMES overrides the frame count (for profiling runs).
    let frames = std::env::var("DSN_SIM_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let size = Size::new(192, 256);
    bench("rigid, smooth", SimConfig::new(1, size), frames);
    let mut d = SimConfig::new(2, size);
    d.deforming = true;
    bench("deforming, smooth", d, frames);
    let mut r = SimConfig::new(3, size);
    r.motion = Motion::Random;
    bench("rigid, random motion", r, frames);
}
