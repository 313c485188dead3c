//! The same bits on every target and tier: the committed trained tiny int8 and f16 blobs run a few
//! frames of seeded input (the state carried), and a digest of every frame's disparity, pose and
//! state bytes must equal the one recorded in `tests/data/network_golden.txt`. CI runs this on
//! x86-64 (every tier the host has) and on aarch64 under qemu-user, so a kernel or a compiler that
//! changes one bit anywhere fails here.
//!
//! After a deliberate change of the numerics (and the bit-exact suite against numpy passing),
//! re-record with `DSN_BLESS=1 cargo test -p dsn-core --test network_golden`.

mod support;

use dsn_core::Tier;
use support::data;

const INT8_FRAMES: usize = 5;
const F16_FRAMES: usize = 2;

fn fnv(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    h
}

/// Per frame: the FNV-1a digest of disparity, pose and state bytes, for `blob` on `tier`.
fn digests(blob: &str, frames: usize, tier: Tier) -> Vec<u64> {
    support::run_frames(blob, frames, tier).iter().map(|b| fnv(0xcbf2_9ce4_8422_2325, b)).collect()
}

fn golden() -> Vec<(String, Vec<u64>)> {
    let text = std::fs::read_to_string(data("network_golden.txt")).unwrap_or_default();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .filter_map(|l| {
            let mut p = l.split_whitespace();
            let name = p.next()?.to_string();
            Some((name, p.map(|v| u64::from_str_radix(v, 16).expect("hex digest")).collect()))
        })
        .collect()
}

#[test]
fn tiny_int8_and_f16_give_the_recorded_bits_on_every_tier() {
    let blobs = [("tiny-int8.dsn", INT8_FRAMES), ("tiny-f16.dsn", F16_FRAMES)];
    let want = golden();
    let mut record = String::from("# blob, then per frame the FNV-1a digest of disparity, pose and state bytes (core/tests/network_golden.rs)\n");
    for (blob, frames) in blobs {
        let tiers: Vec<Tier> = Tier::ALL.into_iter().filter(|t| t.available()).collect();
        let reference = digests(blob, frames, Tier::Scalar);
        for &t in &tiers[1..] {
            assert_eq!(digests(blob, frames, t), reference, "{blob}: tier {} differs from scalar", t.name());
        }
        record.push_str(&format!("{blob} {}\n", reference.iter().map(|d| format!("{d:016x}")).collect::<Vec<_>>().join(" ")));
        if std::env::var_os("DSN_BLESS").is_none() {
            let w = want.iter().find(|(n, _)| n == blob).unwrap_or_else(|| panic!("no digest for {blob} in tests/data/network_golden.txt"));
            assert_eq!(reference, w.1, "{blob}: the bits changed on {} (tiers {:?})", std::env::consts::ARCH, tiers.iter().map(|t| t.name()).collect::<Vec<_>>());
        }
        println!("{blob}: {frames} frames, tiers {:?}, {} digests match", tiers.iter().map(|t| t.name()).collect::<Vec<_>>(), reference.len());
    }
    if std::env::var_os("DSN_BLESS").is_some() {
        std::fs::write(data("network_golden.txt"), record).unwrap();
    }
}
