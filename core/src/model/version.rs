//! A model's version: the start of the sha256 of its file's bytes, the same in the server
//! (GetModelInfo, every prediction, the online state's key) and in the offline replay.

use sha2::{Digest, Sha256};

/// Hex digits of the sha256 that name a model's version.
pub const VERSION_HEX: usize = 12;

/// The first [`VERSION_HEX`] hex digits of the sha256 of `bytes`.
pub fn version_of(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .take(VERSION_HEX / 2)
        .map(|b| format!("{b:02x}"))
        .collect()
}
