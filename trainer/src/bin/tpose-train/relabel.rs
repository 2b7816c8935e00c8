//! `tpose-train relabel MODEL.onnx…`: rewrites, in place, what a model records of its data
//! (`data`, `split`) with paths relative to the data root (`$TPOSE_DATA`) and the digests of
//! the data files they name; the graph and weights stay byte for byte.

use std::path::PathBuf;

use tpose_core::model::{TractModel, rewrite_meta};
use tpose_core::{Result, data_root};
use tpose_train::provenance::{digests, relabel};

/// Relabels every model in `models`, printing what each now records.
pub fn run_relabel(models: &[PathBuf]) -> Result<()> {
    let root = data_root();
    for path in models {
        let mut meta = TractModel::load(path)?.meta;
        let (data, mut found) = relabel(&meta.data, &root);
        let (split, found_split) = relabel(&meta.split, &root);
        found.extend(found_split);
        meta.data = data;
        meta.split = split;
        if !found.is_empty() {
            meta.data_files = digests(&found, &root)?;
        }
        rewrite_meta(path, path, &meta)?;
        // The rewritten file must load as before.
        TractModel::load(path)?;
        println!(
            "{}: data `{}`, split `{}`, {} data files",
            path.display(),
            meta.data,
            meta.split,
            meta.data_files.len()
        );
    }
    Ok(())
}
