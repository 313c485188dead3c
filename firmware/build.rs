//! Puts memory.x on the linker's path and the blob the image carries in OUT_DIR/model.dsn:
//! `DSN_FIRMWARE_BLOB` if set (CI sets it to a corrupted copy, to check the printed error), else
//! data/micro-int8.dsn.

use std::env;
use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    std::fs::copy("memory.x", out.join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-env-changed=DSN_FIRMWARE_BLOB");
    let blob = env::var_os("DSN_FIRMWARE_BLOB").map_or_else(|| PathBuf::from("data/micro-int8.dsn"), PathBuf::from);
    println!("cargo:rerun-if-changed={}", blob.display());
    std::fs::copy(&blob, out.join("model.dsn")).unwrap_or_else(|e| panic!("cannot copy the blob {}: {e}", blob.display()));
}
