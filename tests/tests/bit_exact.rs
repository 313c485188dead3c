//! Bit-exact: the Rust engines against the independent numpy simulator (reference/dsn_sim_numpy.py),
//! on every output and every state tensor of every frame.
//!
//! The simulator's results are committed as digests (tests/data/numpy_digests.txt: one CRC-32 per
//! frame and tensor, stamped with the simulator's version and each blob's CRC-32;
//! tests/src/numpy_cases.rs has the cases and the format). The default run needs no Python: it runs
//! the engines and compares their digests with the committed ones (the micro graphs at f16 and int8
//! over 30 frames, f16 tiny over 30, int8 tiny over 10 and 30, edge at f16 and int8 over 30).
//! `--ignored` runs numpy live over every case and requires it to reproduce the committed file: so
//! on every CI run the engines equal the file and numpy equals the file.
//!
//! After a deliberate change of a model or the converter: `DSN_BLESS=1 cargo test -p dsn-tests
//! --test bit_exact -- --ignored numpy_regenerates` rewrites the file from numpy (never from the
//! engine). A mismatch names the case, frame and tensor; `cargo run --release -p dsn-tests
//! --example numpy_diff -- CASE` runs both live and prints the first differing element.

use std::time::Instant;

use dsn_tests::numpy_cases::{self, check, digest, Case, DigestFile, CASES};

fn committed() -> DigestFile {
    DigestFile::load(&numpy_cases::digests_path()).unwrap_or_else(|e| panic!("{e}"))
}

/// The engine's digests of a case against the committed numpy digests.
fn engine_matches_committed(names: &[&str]) {
    let file = committed();
    for name in names {
        let case: Case = numpy_cases::case(name).unwrap();
        let t0 = Instant::now();
        let blob = numpy_cases::blob(&case);
        let rgb = numpy_cases::case_frames(&case, &blob);
        let run = numpy_cases::run_rust(&blob, &rgb, case.resets);
        let got = digest(&case, &blob, &run);
        let want = file.cases.get(*name).unwrap_or_else(|| panic!("{name}: no digests committed; run the bless command in tests/src/numpy_cases.rs"));
        if let Err(e) = check(name, &got, want, "engine") {
            panic!("{e}");
        }
        let tensors: usize = got.tensors.iter().map(|f| f.len()).sum();
        println!("{name}: {} frames, {tensors} tensors equal numpy's digests ({:.2} s)", got.frames, t0.elapsed().as_secs_f64());
    }
}

#[test]
fn f16_micro_matches_numpy() {
    engine_matches_committed(&["f16_micro"]);
}

#[test]
fn f16_tiny_matches_numpy() {
    engine_matches_committed(&["f16_tiny"]);
}

#[test]
fn int8_micro_matches_numpy() {
    engine_matches_committed(&["int8_micro"]);
}

#[test]
fn int8_tiny_matches_numpy() {
    engine_matches_committed(&["int8_tiny"]);
}

/// Edge at f16 and int8 and tiny at int8 over 30 frames (a reset at frame 20 each).
#[test]
fn edge_f16_int8_and_tiny_int8_30_frames_match_numpy() {
    engine_matches_committed(&["f16_edge", "int8_edge", "int8_tiny_30"]);
}

/// The default run covers the cases it says it covers, and every case has committed digests.
#[test]
fn every_case_has_committed_digests() {
    let file = committed();
    for c in CASES {
        let d = file.cases.get(c.name).unwrap_or_else(|| panic!("{}: no digests committed", c.name));
        assert_eq!(d.frames, c.frames, "{}", c.name);
        assert_eq!(d.resets, c.resets, "{}", c.name);
        assert!(d.tensors.iter().all(|f| f.len() >= 2), "{}: disparity and pose at least", c.name);
    }
    assert_eq!(file.cases.len(), CASES.len(), "the file has cases the suite does not know");
    assert!(!file.simulator.is_empty());
}

/// A changed digest is found and named by frame and tensor, with the command for the element.
#[test]
fn a_changed_digest_is_reported_by_frame_and_tensor() {
    let file = committed();
    let want = &file.cases["int8_micro"];
    let mut got = want.clone();
    got.tensors[5][1].2 ^= 1;
    let e = check("int8_micro", &got, want, "engine").unwrap_err();
    let pose = &want.tensors[5][1].0;
    assert!(e.contains("frame 5") && e.contains(&format!("tensor {pose}")) && e.contains("numpy_diff -- int8_micro"), "{e}");
    let mut other_blob = want.clone();
    other_blob.blob_crc ^= 1;
    assert!(check("int8_micro", &other_blob, want, "engine").unwrap_err().contains("blob"));
    assert!(check("int8_micro", want, want, "engine").is_ok());
}

/// numpy live over every case: it must reproduce the committed file exactly (simulator version,
/// blob CRCs, every digest). With `DSN_BLESS=1` it writes the file instead. Needs numpy.
#[test]
#[ignore]
fn numpy_regenerates_the_committed_digests() {
    let mut fresh = DigestFile { simulator: numpy_cases::simulator_version(), ..Default::default() };
    for case in CASES {
        let t0 = Instant::now();
        let blob = numpy_cases::blob(&case);
        let rgb = numpy_cases::case_frames(&case, &blob);
        let run = numpy_cases::run_numpy(case.name, &blob, &rgb, case.resets);
        fresh.cases.insert(case.name.to_string(), digest(&case, &blob, &run));
        println!("{}: numpy {:.2} s", case.name, t0.elapsed().as_secs_f64());
    }
    let path = numpy_cases::digests_path();
    if std::env::var("DSN_BLESS").as_deref() == Ok("1") {
        std::fs::write(&path, fresh.render()).unwrap();
        println!("wrote {}", path.display());
        return;
    }
    let file = committed();
    assert_eq!(fresh.simulator, file.simulator, "the simulator's version changed; bless the digests (tests/src/numpy_cases.rs)");
    for (name, got) in &fresh.cases {
        let want = file.cases.get(name).unwrap_or_else(|| panic!("{name}: no digests committed"));
        if let Err(e) = check(name, got, want, "numpy live") {
            panic!("{e}");
        }
    }
    assert_eq!(fresh.render(), std::fs::read_to_string(&path).unwrap(), "same digests, different text: bless the file");
}
