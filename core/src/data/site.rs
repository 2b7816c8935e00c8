//! The three data sets as sites of the cross-site benchmark (leave one data set out), each with
//! the same three parts: `train`, `val` (early stopping, configuration choices) and `test` (only
//! ever scored). ETH/UCY has its own parts (the training and validation halves of every scene;
//! the five folds' test scenes); ATC and L-CAS come without a split, so their persons are cut by
//! the one hash of [`split`](super::split) into bands: test the first 20 % (the ATC persons the
//! site loop holds out), val the next 10 %, train the rest.

use std::path::{Path, PathBuf};

use super::split::band_by_person;
use super::{Dataset, ETH_UCY_FOLDS, Format, LoadOptions, load};
use crate::{Error, Result};

/// The sites, by the names of their folders under the data root.
pub const SITES: [&str; 3] = ["eth-ucy", "atc", "lcas"];

/// Share of persons in the test band of a site without its own split.
pub const TEST_FRACTION: f64 = 0.2;
/// Share of persons in the validation band after it.
pub const VAL_FRACTION: f64 = 0.1;

/// Which part of a site.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SitePart {
    Train,
    Val,
    Test,
}

impl SitePart {
    pub fn parse(s: &str) -> std::result::Result<SitePart, String> {
        match s {
            "train" => Ok(SitePart::Train),
            "val" => Ok(SitePart::Val),
            "test" => Ok(SitePart::Test),
            other => Err(format!(
                "unknown site part `{other}`: expected train, val or test"
            )),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            SitePart::Train => "train",
            SitePart::Val => "val",
            SitePart::Test => "test",
        }
    }

    /// The band of the person hash (as shares in [0, 1)) of a site without its own split.
    fn band(self) -> (f64, f64) {
        match self {
            SitePart::Test => (0.0, TEST_FRACTION),
            SitePart::Val => (TEST_FRACTION, TEST_FRACTION + VAL_FRACTION),
            SitePart::Train => (TEST_FRACTION + VAL_FRACTION, 1.0),
        }
    }
}

/// Checks a site name.
pub fn parse_site(s: &str) -> std::result::Result<String, String> {
    if SITES.contains(&s) {
        Ok(s.to_string())
    } else {
        Err(unknown_site(s))
    }
}

fn unknown_site(s: &str) -> String {
    format!("unknown site `{s}`: expected one of {}", SITES.join(", "))
}

/// The files of an ETH/UCY part: every scene's training (or validation) half, or the five test
/// scenes. The `eth` fold's folders hold every scene's halves except biwi_eth's, which the
/// `hotel` fold holds.
pub fn eth_ucy_paths(root: &Path, part: SitePart) -> Vec<PathBuf> {
    let eth = root.join("eth-ucy");
    match part {
        SitePart::Train => vec![
            eth.join("eth/train"),
            eth.join("hotel/train/biwi_eth_train.txt"),
        ],
        SitePart::Val => vec![eth.join("eth/val"), eth.join("hotel/val/biwi_eth_val.txt")],
        SitePart::Test => ETH_UCY_FOLDS
            .iter()
            .map(|f| eth.join(f).join("test"))
            .collect(),
    }
}

/// Loads one part of one site at `opts.dt` (which must be set: sites differ in native rate).
pub fn load_site(root: &Path, site: &str, part: SitePart, opts: &LoadOptions) -> Result<Dataset> {
    if opts.dt.is_none() {
        return Err(Error::InvalidArgument(
            "sites load at one step: give --dt".into(),
        ));
    }
    let mut ds = match site {
        "eth-ucy" => {
            let mut sets = eth_ucy_paths(root, part)
                .into_iter()
                .map(|p| load(&p, Some(Format::EthUcy), opts));
            let mut all = sets
                .next()
                .ok_or_else(|| Error::InvalidArgument("no eth-ucy files".into()))??;
            for ds in sets {
                append(&mut all, ds?);
            }
            all
        }
        "atc" | "lcas" => {
            let format = if site == "atc" {
                Some(Format::Atc)
            } else {
                None
            };
            let mut ds = load(&root.join(site), format, opts)?;
            let (lo, hi) = part.band();
            ds.tracks = band_by_person(ds.tracks, lo, hi);
            ds
        }
        other => {
            return Err(Error::InvalidArgument(unknown_site(other)));
        }
    };
    ds.name = format!("{site} ({})", part.name());
    Ok(ds)
}

/// Loads the same part of several sites into one set (formats mixed; one step).
pub fn load_sites(
    root: &Path,
    sites: &[String],
    part: SitePart,
    opts: &LoadOptions,
) -> Result<Dataset> {
    let mut all: Option<Dataset> = None;
    for s in sites {
        let ds = load_site(root, s, part, opts)?;
        match &mut all {
            None => all = Some(ds),
            Some(a) => {
                a.name = format!("{} + {}", a.name, ds.name);
                append(a, ds);
            }
        }
    }
    all.ok_or_else(|| Error::InvalidArgument("no site given".into()))
}

fn append(all: &mut Dataset, ds: Dataset) {
    all.absolute_time &= ds.absolute_time;
    all.tracks.extend(ds.tracks);
    all.report.files += ds.report.files;
    all.report.rows += ds.report.rows;
    all.report.gap_splits += ds.report.gap_splits;
    all.report.short_pieces += ds.report.short_pieces;
    for (why, n) in ds.report.skipped_rows {
        *all.report.skipped_rows.entry(why).or_default() += n;
    }
}
