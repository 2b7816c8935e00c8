//! The server's configuration loader on an arbitrary `tpose.toml`: whatever loads has passed
//! validation, so building the server's state from it must not fail on a value the loader let
//! through (the models are not loaded: that reads files).

#![no_main]

use libfuzzer_sys::fuzz_target;
use tpose::server::config::ServerConfig;
use tpose_config::Validate;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(dir) = tempfile::tempdir() else {
        return;
    };
    let path = dir.path().join("tpose.toml");
    if std::fs::write(&path, text).is_err() {
        return;
    }
    let Ok(cfg) = ServerConfig::load(Some(&path), &[]) else {
        return;
    };
    // A valid configuration validates again, and its limits are usable.
    assert!(cfg.validate().is_ok(), "a loaded configuration does not validate again");
    assert!(cfg.inference_threads >= 1 && cfg.limits.max_sessions >= 1);
});
