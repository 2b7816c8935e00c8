//! A 3DOF pose in the world frame (ROS REP 103: x forward/east, y left/north, yaw counter-clockwise
//! from the x axis) and the angle arithmetic every other module shares.

use std::f64::consts::{PI, TAU};

/// One observation of one person: time in seconds, position in metres, yaw in radians.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose {
    pub fn new(t: f64, x: f64, y: f64, yaw: f64) -> Self {
        Pose { t, x, y, yaw }
    }

    /// Euclidean distance between the positions of two poses.
    pub fn distance(&self, other: &Pose) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// Wraps an angle into (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TAU) - PI;
    // rem_euclid maps π to -π; keep the half-open interval (-π, π].
    if w <= -PI { w + TAU } else { w }
}

/// The absolute yaw difference on the circle, in [0, π]: min(|a − b|, 2π − |a − b|) after wrapping.
pub fn angle_distance(a: f64, b: f64) -> f64 {
    let d = (wrap_angle(a) - wrap_angle(b)).abs();
    d.min(TAU - d)
}

/// Interpolates between two angles along the shorter arc; `s` in [0, 1].
pub fn lerp_angle(a: f64, b: f64, s: f64) -> f64 {
    wrap_angle(a + wrap_angle(b - a) * s)
}

/// The z and w parts of the quaternion of a rotation by `yaw` about z: (sin(yaw/2), cos(yaw/2)).
pub fn yaw_to_quat(yaw: f64) -> (f64, f64) {
    let half = 0.5 * yaw;
    (half.sin(), half.cos())
}

/// The yaw (euler_z) of a rotation about z given its quaternion's z and w parts; need not be unit.
pub fn quat_to_yaw(qz: f64, qw: f64) -> f64 {
    wrap_angle(2.0 * qz.atan2(qw))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_half_open_interval() {
        assert!((wrap_angle(PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-7.0) - (-7.0 + TAU)).abs() < 1e-12);
    }

    #[test]
    fn angle_distance_crosses_the_wrap() {
        let a = 179f64.to_radians();
        let b = -179f64.to_radians();
        assert!((angle_distance(a, b).to_degrees() - 2.0).abs() < 1e-9);
        assert!((angle_distance(0.0, PI) - PI).abs() < 1e-12);
    }

    #[test]
    fn lerp_angle_takes_the_short_way() {
        let a = 170f64.to_radians();
        let b = -170f64.to_radians();
        let mid = lerp_angle(a, b, 0.5);
        assert!((mid.abs() - PI).abs() < 1e-9, "mid {mid}");
        let q = lerp_angle(a, b, 0.25).to_degrees();
        assert!((q - 175.0).abs() < 1e-9, "q {q}");
    }

    #[test]
    fn quaternion_round_trip() {
        for deg in [
            -179.9, -135.0, -90.0, -1.0, 0.0, 1.0, 45.0, 90.0, 179.9, 180.0,
        ] {
            let yaw = f64::to_radians(deg);
            let (qz, qw) = yaw_to_quat(yaw);
            assert!((qz * qz + qw * qw - 1.0).abs() < 1e-12);
            assert!(angle_distance(quat_to_yaw(qz, qw), yaw) < 1e-12, "{deg}");
            // A scaled (unnormalised) quaternion is the same rotation.
            assert!(angle_distance(quat_to_yaw(3.0 * qz, 3.0 * qw), yaw) < 1e-12);
            // q and -q are the same rotation.
            assert!(angle_distance(quat_to_yaw(-qz, -qw), yaw) < 1e-12);
        }
    }
}
