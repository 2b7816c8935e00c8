//! The data a model says it learnt from, found again under the data root: what a fine-tune
//! rehearses (so the model does not forget the sites it knew) and the validation parts it is
//! held to. Read from its metadata as `train` writes it ([`crate::provenance`]): `data` is
//! `sites S, … (train parts)` or relative paths joined by ` + `; `split` is `validation: …`
//! (the sites' val parts, or relative paths) or a share of persons held out by hash. A model
//! made by `adapt` keeps its first model's in `training["rehearsal"]` / `["rehearsal_split"]`.

use std::path::{Path, PathBuf};

use tpose_core::data::site::{SITES, SitePart, load_sites};
use tpose_core::data::split::{Part, split_by_person};
use tpose_core::data::{Dataset, LoadOptions, load_all};
use tpose_core::error::{Error, Result};
use tpose_core::model::ModelMeta;

/// Where a model's training and validation data were, as its metadata says.
#[derive(Debug, Clone, PartialEq)]
pub enum Recorded {
    /// The named sites' train parts, validated on their val parts.
    Sites(Vec<String>),
    /// Files or folders under the data root; validation on `val`, or (when empty) the share
    /// `val_fraction` of `train`'s persons held out by hash.
    Paths {
        train: Vec<PathBuf>,
        val: Vec<PathBuf>,
        val_fraction: f64,
    },
}

/// The metadata's own description of its data (the first model's, for an adapted one).
pub fn descriptions(meta: &ModelMeta) -> (String, String) {
    let data = meta.training.get("rehearsal").unwrap_or(&meta.data);
    let split = meta.training.get("rehearsal_split").unwrap_or(&meta.split);
    (data.clone(), split.clone())
}

/// Parses a model's `data` and `split` (see the module's doc).
pub fn parse(data: &str, split: &str) -> Result<Recorded> {
    if let Some(rest) = data.strip_prefix("sites ") {
        let list = rest.split(" (").next().unwrap_or(rest);
        let sites: Vec<String> = list.split(", ").map(str::trim).map(String::from).collect();
        if sites.is_empty() || !sites.iter().all(|s| SITES.contains(&s.as_str())) {
            return Err(Error::InvalidArgument(format!(
                "the model's data `{data}` names sites outside {SITES:?}"
            )));
        }
        return Ok(Recorded::Sites(sites));
    }
    let paths = |s: &str| -> Vec<PathBuf> {
        s.split(" + ")
            .map(str::trim)
            .filter(|p| !p.is_empty())
            .map(PathBuf::from)
            .collect()
    };
    let train = paths(data);
    if train.is_empty() {
        return Err(Error::InvalidArgument("the model records no data".into()));
    }
    if let Some(v) = split.strip_prefix("validation: ") {
        return Ok(Recorded::Paths {
            train,
            val: paths(v),
            val_fraction: 0.0,
        });
    }
    let share = split
        .split_whitespace()
        .next()
        .and_then(|n| n.parse::<f64>().ok())
        .filter(|p| (0.0..100.0).contains(p) && *p > 0.0)
        .ok_or_else(|| {
            Error::InvalidArgument(format!(
                "the model's split `{split}` is not one train writes"
            ))
        })?;
    Ok(Recorded::Paths {
        train,
        val: Vec::new(),
        val_fraction: share / 100.0,
    })
}

/// The recorded data loaded from under `root`: (train, validation), at `opts`' step.
pub fn load(rec: &Recorded, root: &Path, opts: &LoadOptions) -> Result<(Dataset, Dataset)> {
    match rec {
        Recorded::Sites(sites) => Ok((
            load_sites(root, sites, SitePart::Train, opts)?,
            load_sites(root, sites, SitePart::Val, opts)?,
        )),
        Recorded::Paths {
            train,
            val,
            val_fraction,
        } => {
            let under = |ps: &[PathBuf]| -> Result<Vec<PathBuf>> {
                ps.iter()
                    .map(|p| {
                        let full = root.join(p);
                        if p.is_absolute() || !full.exists() {
                            Err(Error::InvalidArgument(format!(
                                "the model's data `{}` is not under the data root",
                                p.display()
                            )))
                        } else {
                            Ok(full)
                        }
                    })
                    .collect()
            };
            let all = load_all(&under(train)?, None, opts)?;
            if val.is_empty() {
                let mut tr = all.clone();
                tr.tracks = split_by_person(all.tracks.clone(), *val_fraction, Part::Train);
                let mut va = all;
                va.tracks = split_by_person(va.tracks, *val_fraction, Part::Val);
                Ok((tr, va))
            } else {
                Ok((all, load_all(&under(val)?, None, opts)?))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_train_writes_parses_back() {
        assert_eq!(
            parse(
                "sites eth-ucy, atc, lcas (train parts)",
                "validation: the sites' val parts"
            )
            .ok(),
            Some(Recorded::Sites(vec![
                "eth-ucy".into(),
                "atc".into(),
                "lcas".into()
            ]))
        );
        assert_eq!(
            parse(
                "eth-ucy/eth/train + eth-ucy/hotel/train/biwi_eth_train.txt",
                "validation: eth-ucy/eth/val"
            )
            .ok(),
            Some(Recorded::Paths {
                train: vec![
                    "eth-ucy/eth/train".into(),
                    "eth-ucy/hotel/train/biwi_eth_train.txt".into()
                ],
                val: vec!["eth-ucy/eth/val".into()],
                val_fraction: 0.0,
            })
        );
        let held = parse(
            "atc",
            "20 % of persons held out by hash (tpose_core::data::split)",
        );
        assert!(
            matches!(held, Ok(Recorded::Paths { val_fraction, .. }) if (val_fraction - 0.2).abs() < 1e-12)
        );
        assert!(parse("sites mars (train parts)", "").is_err());
        assert!(parse("atc", "whatever").is_err());
        assert!(parse("", "validation: x").is_err());
    }
}
