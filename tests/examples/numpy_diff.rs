//! Runs one bit-exact case (tests/src/numpy_cases.rs) through the Rust engine and the numpy
//! simulator live, and prints the first differing element of every frame and tensor that differs.
//! Needs numpy (reference/requirements-ci.txt).
//!
//! `cargo run --release -p dsn-tests --example numpy_diff -- CASE` (CASE as in the digest file,
//! e.g. `int8_tiny`); exits 1 if anything differs.

use dsn_tests::numpy_cases::{self, CASES};

fn main() {
    let name = std::env::args().nth(1).unwrap_or_default();
    let Some(case) = numpy_cases::case(&name) else {
        let names: Vec<&str> = CASES.iter().map(|c| c.name).collect();
        eprintln!("usage: numpy_diff CASE, one of {}", names.join(", "));
        std::process::exit(2);
    };
    let blob = numpy_cases::blob(&case);
    let rgb = numpy_cases::case_frames(&case, &blob);
    let tensors = numpy_cases::compared(&blob);
    let ours = numpy_cases::run_rust(&blob, &rgb, case.resets);
    let theirs = numpy_cases::run_numpy(case.name, &blob, &rgb, case.resets);
    let mut differ = 0;
    for (t, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        for ((x, y), info) in a.iter().zip(b).zip(&tensors) {
            let size = info.dtype.size();
            let differing: Vec<usize> = (0..x.len() / size).filter(|&i| x[i * size..(i + 1) * size] != y[i * size..(i + 1) * size]).collect();
            if let Some(&i) = differing.first() {
                differ += 1;
                println!(
                    "frame {t}, tensor {} ({:?}, {} elements): first difference at element {i}: engine {}, numpy {} ({} elements differ)",
                    info.name,
                    info.dtype,
                    x.len() / size,
                    numpy_cases::element(x, info.dtype, i),
                    numpy_cases::element(y, info.dtype, i),
                    differing.len()
                );
            }
        }
    }
    if differ == 0 {
        println!("{name}: {} frames, every tensor equal", ours.len());
    } else {
        std::process::exit(1);
    }
}
