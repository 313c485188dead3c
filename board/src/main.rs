//! dsn-board: the binary that runs on an endoscope processing box.
//!
//! Today it only reports what it is; capture, display and simulation arrive with their issues.
fn main() {
    println!("dsn-board {}: not yet able to capture; see README.md", env!("CARGO_PKG_VERSION"));
}
