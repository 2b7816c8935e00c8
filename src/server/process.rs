//! What the server sets for its whole process before it serves: here, whether transparent huge
//! pages may back its memory (`huge_pages`).

/// Lets transparent huge pages back this process's memory (`allowed`) or keeps them off
/// (`PR_SET_THP_DISABLE`). Off is the server's default: mimalloc asks for huge pages, and the
/// first touch of each zeroes 2 MiB, or waits on the kernel compacting memory for one, inside a
/// frame. The flag is inherited across exec, so `allowed` also clears what a parent set. Call
/// it before the models load and the first frames allocate (pages already faulted in stay).
pub fn huge_pages(allowed: bool) -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    nix::sys::prctl::set_thp_disable(!allowed).map_err(std::io::Error::from)?;
    #[cfg(not(target_os = "linux"))]
    let _ = allowed;
    Ok(())
}
