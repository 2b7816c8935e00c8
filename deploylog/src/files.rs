//! The log's files: `<replica>-<unix ms>.mcap` (names sort by when they were begun), the folder's
//! listing, and the pruning that keeps the folder under its disk bound and retention.

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The name of a file begun at `at` by `replica` (characters other than `[A-Za-z0-9._-]` become
/// `_`, so a replica id cannot reach outside the folder).
pub fn file_name(replica: &str, at: SystemTime, seq: u64) -> String {
    let ms = at
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
        .as_millis();
    let safe: String = replica
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{safe}-{ms:013}-{seq:04}.mcap")
}

/// One log file of the folder.
#[derive(Debug, Clone)]
pub struct LogFile {
    pub path: PathBuf,
    pub bytes: u64,
    pub modified: SystemTime,
}

/// The `.mcap` files of `dir` (not its subfolders), oldest first by name.
pub fn list(dir: &Path) -> std::io::Result<Vec<LogFile>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let path = entry.path();
        if path.extension().and_then(|e| e.to_str()) != Some("mcap") {
            continue;
        }
        let meta = entry.metadata()?;
        if !meta.is_file() {
            continue;
        }
        out.push(LogFile {
            path,
            bytes: meta.len(),
            modified: meta.modified().unwrap_or(UNIX_EPOCH),
        });
    }
    out.sort_by(|a, b| a.path.file_name().cmp(&b.path.file_name()));
    Ok(out)
}

/// Deletes the oldest files of `dir` while all of them hold more than `max_total_bytes`, and
/// every file last written more than `retention` ago (`None`: no age limit); never `active`,
/// the file being written. Returns the files deleted.
pub fn prune(
    dir: &Path,
    active: Option<&Path>,
    max_total_bytes: u64,
    retention: Option<Duration>,
    now: SystemTime,
) -> std::io::Result<Vec<PathBuf>> {
    let files = list(dir)?;
    let mut total: u64 = files.iter().map(|f| f.bytes).sum();
    let mut deleted = Vec::new();
    for f in files {
        if Some(f.path.as_path()) == active {
            continue;
        }
        let expired =
            retention.is_some_and(|r| now.duration_since(f.modified).unwrap_or_default() > r);
        if total > max_total_bytes || expired {
            std::fs::remove_file(&f.path)?;
            total = total.saturating_sub(f.bytes);
            deleted.push(f.path);
        }
    }
    Ok(deleted)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_sort_by_time_and_stay_in_the_folder() {
        let t = UNIX_EPOCH + Duration::from_millis(1_700_000_000_123);
        let a = file_name("../etc/x y", t, 0);
        assert_eq!(a, ".._etc_x_y-1700000000123-0000.mcap");
        let b = file_name("r", t + Duration::from_millis(1), 0);
        let c = file_name("r", t, 1);
        assert!(c < b);
    }

    #[test]
    fn prune_deletes_oldest_first_and_spares_the_active_file() -> std::io::Result<()> {
        let dir = tempfile::tempdir()?;
        let t = UNIX_EPOCH + Duration::from_secs(1_700_000_000);
        let names: Vec<PathBuf> = (0..4)
            .map(|i| {
                dir.path()
                    .join(file_name("r", t + Duration::from_secs(i), 0))
            })
            .collect();
        for n in &names {
            std::fs::write(n, [0u8; 100])?;
        }
        std::fs::write(dir.path().join("notes.txt"), [0u8; 1000])?;
        // 400 bytes of logs, bound 250: the two oldest go, though the oldest is active.
        let gone = prune(dir.path(), Some(&names[0]), 250, None, SystemTime::now())?;
        assert_eq!(gone, vec![names[1].clone(), names[2].clone()]);
        assert!(names[0].exists() && names[3].exists());
        // Everything older than a second (all of them, now) but the active file.
        std::thread::sleep(Duration::from_millis(1100));
        let gone = prune(
            dir.path(),
            Some(&names[0]),
            u64::MAX,
            Some(Duration::from_secs(1)),
            SystemTime::now(),
        )?;
        assert_eq!(gone, vec![names[3].clone()]);
        assert!(dir.path().join("notes.txt").exists());
        Ok(())
    }
}
