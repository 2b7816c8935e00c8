//! Which of the CPU's instruction sets tract's kernels may use. tract probes the CPU once, at its
//! first kernel call, so the choice is made before any model loads (server, trainer, benches).

use tract_onnx::prelude::tract_linalg;

use crate::error::{Error, Result};

/// The kernel choice (`kernels` in the server configuration).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernels {
    /// The measured choice for this CPU: [`Kernels::Avx2`] on AMD Zen 4, else what tract picks.
    /// A `TRACT_CPU_ISA` in the environment wins over it.
    Auto,
    /// Everything the CPU has, as tract probes it.
    Native,
    /// On x86-64, leave AVX-512 out: its 512-bit multiply-adds run as two 256-bit halves on Zen 4,
    /// where tract's AVX2 kernels measured 7-8 % faster at batch 20-256 (`benches/run.sh`).
    Avx2,
}

impl Kernels {
    pub fn parse(s: &str) -> Result<Kernels> {
        match s {
            "auto" => Ok(Kernels::Auto),
            "native" => Ok(Kernels::Native),
            "avx2" => Ok(Kernels::Avx2),
            other => Err(Error::InvalidArgument(format!(
                "kernels `{other}` must be auto, native or avx2"
            ))),
        }
    }
}

/// Applies `k` and returns the `TRACT_CPU_ISA` edit now in force (`None`: tract's own probe).
/// Has no effect once tract has run a kernel in this process.
pub fn choose(k: Kernels) -> Option<String> {
    let from_env = std::env::var("TRACT_CPU_ISA").ok();
    let edit = match k {
        Kernels::Native => None,
        Kernels::Auto if from_env.is_some() => return from_env,
        Kernels::Auto if !is_zen4() => None,
        Kernels::Auto | Kernels::Avx2 => cfg!(target_arch = "x86_64").then(|| "-avx512f".into()),
    };
    // An empty edit rather than `set(None)`: tract stores a knob as its rendering, and None
    // renders as "(unset)", which it would read back as a feature name and warn about.
    tract_linalg::knobs::TRACT_CPU_ISA.set(Some(edit.clone().unwrap_or_default()));
    edit
}

/// A field of the first processor in `/proc/cpuinfo` (`None` off Linux or when absent).
pub fn cpuinfo(key: &str) -> Option<String> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    info.lines()
        .find(|l| l.split(':').next().is_some_and(|k| k.trim() == key))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
}

/// AMD family 25 with AVX-512: Zen 4 (Zen 3 shares the family but has no AVX-512; Zen 5, family
/// 26, runs 512-bit multiply-adds whole).
pub fn is_zen4() -> bool {
    let field = |name: &str| cpuinfo(name).unwrap_or_default();
    field("vendor_id") == "AuthenticAMD"
        && field("cpu family") == "25"
        && field("flags").split_whitespace().any(|f| f == "avx512f")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn native_leaves_tract_a_clean_edit() {
        // Whatever the environment said, `native` leaves tract an edit with no tokens (tract
        // warns about any it cannot name).
        assert_eq!(choose(Kernels::Native), None);
        let edit = tract_linalg::knobs::TRACT_CPU_ISA.get();
        assert_eq!(edit.as_deref(), Some(""), "{edit:?}");
    }

    #[test]
    fn choices_parse_and_others_are_refused() {
        assert_eq!(Kernels::parse("auto").ok(), Some(Kernels::Auto));
        assert_eq!(Kernels::parse("avx2").ok(), Some(Kernels::Avx2));
        let e = Kernels::parse("fast").err().map(|e| e.to_string());
        assert!(e.is_some_and(|m| m.contains("auto, native or avx2")));
    }
}
