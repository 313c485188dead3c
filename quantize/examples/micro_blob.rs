//! Writes the micro model (every layer kind at 8 x 8 pixels) as f32, f16 and int8 blobs into the
//! folder given, e.g. as seeds for the blob fuzzer:
//! `cargo run -p dsn-quantize --example micro_blob -- fuzz/corpus/parse_blob`
//! writes `micro.dsn`, `micro-f16.dsn` and `micro-int8.dsn` there.
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args().nth(1).unwrap_or_else(|| ".".into());
    let dir = Path::new(&dir);
    std::fs::create_dir_all(dir)?;
    // Calibration: two seeded 8 x 8 sequences of three frames.
    let mut rng = dsn_blob::Rng::xorshift(0x2545_f491);
    let mut byte = move || (rng.next_u64() >> 32) as u8;
    let seqs: Vec<Vec<Vec<u8>>> = (0..2).map(|_| (0..3).map(|_| (0..8 * 8 * 3).map(|_| byte()).collect()).collect()).collect();
    let micro = dsn_quantize::micro::micro_blob();
    let f16 = dsn_quantize::micro::micro_blob_f16();
    let int8 = dsn_quantize::micro::micro_blob_int8(&seqs)?;
    for (name, bytes) in [("micro.dsn", micro), ("micro-f16.dsn", f16), ("micro-int8.dsn", int8)] {
        dsn_quantize::write_atomically(&dir.join(name), &bytes)?;
    }
    Ok(())
}
