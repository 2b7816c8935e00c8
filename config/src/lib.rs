//! tpose-config: the one layered configuration loader of tpose's programs (server, ROS 2 bridge,
//! adaptation job): defaults < TOML file < `PREFIX*` environment < `--set key=value` flags.
//!
//! - [`Loader`] (feature `loader`, on by default): the layers, merged by the `config` crate; every key that no field takes is an
//!   error naming the key, where it came from and the nearest known key ([`loader`]).
//! - [`Error`]: what a configuration can do wrong, each naming its key.
//! - [`check`]: the range checks a `validate()` is written with, so that every value that passes
//!   is one the program works with.
#![forbid(unsafe_code)]

pub mod check;
mod error;
#[cfg(feature = "loader")]
pub mod loader;

pub use error::{Error, Origin, Result};
#[cfg(feature = "loader")]
pub use loader::Loader;

/// A configuration type's own checks: every value against the range in which its program works.
pub trait Validate {
    fn validate(&self) -> Result<()>;
}
