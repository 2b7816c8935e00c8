//! A track: one person's poses on a fixed time grid, as every loader delivers them.

use crate::pose::Pose;

/// One person's trajectory, resampled to a fixed Δt with no gaps.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Unique within its data set: `<file stem>#<person>` (plus `~<n>` for the n-th piece after a gap).
    pub id: String,
    pub poses: Vec<Pose>,
}

impl Track {
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }
}

/// A raw observation as a file gives it, before resampling; `yaw` is `None` where the format has no
/// orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub yaw: Option<f64>,
}
