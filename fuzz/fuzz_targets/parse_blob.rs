//! Fuzzes the blob parser: any bytes must give a model or a typed error, never a panic; a model that
//! parses (and whose arena is small) must also run a step without panicking.
#![no_main]

use dsn_core::{as_bytes_mut, blocks_for, Block64, Executor, Model};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The parser requires 64-byte alignment; give it that so the fuzzer reaches the structure.
    let mut blocks = vec![Block64::default(); blocks_for(data.len())];
    let bytes = &mut as_bytes_mut(&mut blocks)[..data.len()];
    bytes.copy_from_slice(data);
    // Also accept inputs with a stale CRC: patch it so the structural checks are exercised.
    dsn_blob::layout::reseal(bytes);
    let bytes: &[u8] = bytes;
    if let Ok(model) = Model::parse(bytes) {
        if model.arena_len() <= 1 << 20 && model.macs() <= 1 << 22 {
            let mut arena = vec![Block64::default(); blocks_for(model.arena_len())];
            if let Ok(mut exec) = Executor::new(&model, as_bytes_mut(&mut arena)) {
                let _ = exec.run();
                let _ = exec.pose();
                let _ = exec.disparity();
            }
        }
    }
});
