//! Helpers shared by the integration tests: where the real data are.

#![allow(dead_code)]

use std::path::PathBuf;

/// `$TPOSE_DATA` or `../shared/data`; panics with a clear message when the data are missing,
/// because the data-dependent tests must run, never skip.
pub fn data_root() -> PathBuf {
    let root = tpose::data_root();
    assert!(
        root.join("eth-ucy").is_dir(),
        "the real data are missing at {} (set TPOSE_DATA)",
        root.display()
    );
    root
}

pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}
