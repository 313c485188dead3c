//! Writes the micro model blob (every layer kind at 8 x 8 pixels) to the path given, e.g. as a seed
//! for the blob fuzzer: `cargo run -p dsn-quantize --example micro_blob -- fuzz/seeds/micro.dsn`.
fn main() -> std::io::Result<()> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "micro.dsn".into());
    dsn_quantize::write_atomically(std::path::Path::new(&path), &dsn_quantize::micro::micro_blob())
}
