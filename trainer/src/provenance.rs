//! What a model records of its data: data sets named by their paths relative to the data root
//! (`$TPOSE_DATA`), never the absolute paths of the machine that trained it, and every data
//! file's sha256, so that a model says what it was trained on wherever it runs.

use std::io::Read;
use std::path::{Component, Path, PathBuf};

use sha2::{Digest, Sha256};
use tpose_core::data::data_files;
use tpose_core::error::{Error, Result};
use tpose_core::model::DataFile;

/// `path` relative to the data root `root`: its place under `root` when it is there; else the
/// longest tail of its components that names something under `root` (a path recorded on another
/// machine, `/elsewhere/data/eth-ucy/zara1/train` → `eth-ucy/zara1/train`); else its file name.
pub fn relative_name(path: &Path, root: &Path) -> String {
    let canon = |p: &Path| p.canonicalize().unwrap_or_else(|_| p.to_path_buf());
    if let Ok(rel) = canon(path).strip_prefix(canon(root)) {
        return slash(rel);
    }
    let parts: Vec<Component<'_>> = path
        .components()
        .filter(|c| matches!(c, Component::Normal(_)))
        .collect();
    for skip in 0..parts.len() {
        let tail: PathBuf = parts[skip..].iter().collect();
        if root.join(&tail).exists() {
            return slash(&tail);
        }
    }
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into(),
    )
}

/// The data sets `paths` as a model records them: relative names joined by ` + `.
pub fn describe(paths: &[PathBuf], root: &Path) -> String {
    paths
        .iter()
        .map(|p| relative_name(p, root))
        .collect::<Vec<_>>()
        .join(" + ")
}

/// Every data file under `paths` (files or folders), by relative name, with its sha256; sorted
/// and without repeats.
pub fn digests(paths: &[PathBuf], root: &Path) -> Result<Vec<DataFile>> {
    let mut out = Vec::new();
    for p in paths {
        // A deployment log's MCAP files, else the text formats' data files.
        let files = match tpose_deploylog::read::log_files(p) {
            Ok(logs) if data_files(p).is_err() => logs,
            _ => data_files(p)?,
        };
        for f in files {
            out.push(DataFile {
                path: relative_name(&f, root),
                sha256: sha256_file(&f)?,
            });
        }
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    out.dedup();
    Ok(out)
}

/// The hex sha256 of a file's bytes.
pub fn sha256_file(path: &Path) -> Result<String> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(io)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(format!("{:x}", h.finalize()))
}

/// A recorded description (`data` or `split`) with every absolute path in it replaced by its
/// relative name, and the paths under `root` it named (for their digests).
pub fn relabel(text: &str, root: &Path) -> (String, Vec<PathBuf>) {
    let mut found = Vec::new();
    let words: Vec<String> = text
        .split(' ')
        .map(|w| {
            if !w.starts_with('/') {
                return w.to_string();
            }
            let rel = relative_name(Path::new(w), root);
            if root.join(&rel).exists() {
                found.push(root.join(&rel));
            }
            rel
        })
        .collect();
    (words.join(" "), found)
}

/// A relative path with `/` between its parts, whatever the platform.
fn slash(p: &Path) -> String {
    p.components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_of_another_machine_become_relative_to_this_data_root() {
        let root = tempfile::tempdir().unwrap();
        let scene = root.path().join("eth-ucy/zara1/train");
        std::fs::create_dir_all(&scene).unwrap();
        std::fs::write(scene.join("a.txt"), "1 1 0 0\n").unwrap();
        let (text, found) = relabel(
            "validation: /some/machine/data/eth-ucy/zara1/train + /gone/x.txt",
            root.path(),
        );
        assert_eq!(text, "validation: eth-ucy/zara1/train + x.txt");
        assert_eq!(found, vec![scene.clone()]);
        assert_eq!(relative_name(&scene, root.path()), "eth-ucy/zara1/train");
        let d = digests(&found, root.path()).unwrap();
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].path, "eth-ucy/zara1/train/a.txt");
        // sha256 of "1 1 0 0\n", as `sha256sum` prints it.
        assert_eq!(
            d[0].sha256,
            "e86ca1c8f5620633452c5847e7f177dd38944967c0cf91aa5e236d940f4f395d"
        );
    }
}
