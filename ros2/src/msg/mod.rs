//! ROS 2 message types, field for field as their `.msg` files define them (CDR serialises fields
//! in order, so the order and the widths here are the wire format): the common ones of
//! `builtin_interfaces`, `std_msgs` and `geometry_msgs` here, the trackers' inputs in
//! [`input`], the planners' and viewers' outputs in [`output`].

pub mod definition;
pub mod input;
pub mod output;

use serde::{Deserialize, Serialize};

/// A ROS 2 type: its package and name, as `ros2 topic info` shows them (`pkg/msg/Name`).
pub trait RosType {
    const PACKAGE: &'static str;
    const NAME: &'static str;

    /// `pkg/msg/Name`: the type's name in bags and in `ros2 topic`.
    fn ros_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// `pkg::msg::dds_::Name_`: the type's name on the DDS wire.
    fn dds_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
}

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// From seconds since the epoch; `None` outside what the message can hold.
    pub fn from_secs(t: f64) -> Option<Time> {
        if !t.is_finite() {
            return None;
        }
        let sec = t.floor();
        let mut nanosec = ((t - sec) * 1e9).round();
        let mut sec = sec;
        if nanosec >= 1e9 {
            sec += 1.0;
            nanosec -= 1e9;
        }
        if sec < f64::from(i32::MIN) || sec > f64::from(i32::MAX) {
            return None;
        }
        Some(Time {
            sec: sec as i32,
            nanosec: nanosec as u32,
        })
    }

    pub fn as_secs(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// `builtin_interfaces/Duration` (same layout as Time).
pub type Duration = Time;

/// `std_msgs/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `geometry_msgs/Point` (also `Vector3`'s layout).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Vector3`.
pub type Vector3 = Point;

/// `geometry_msgs/Point32`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point32 {
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

/// `geometry_msgs/Polygon`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Polygon {
    pub points: Vec<Point32>,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::from_yaw(0.0)
    }
}

impl Quaternion {
    pub fn from_yaw(yaw: f64) -> Quaternion {
        let (s, c) = (yaw / 2.0).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The heading about z, or `None` for an unset (all-zero) or non-finite quaternion: trackers
    /// that know no orientation leave it so.
    pub fn yaw(&self) -> Option<f64> {
        let n = (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt();
        if !n.is_finite() || n < 1e-9 {
            return None;
        }
        let (x, y, z, w) = (self.x / n, self.y / n, self.z / n, self.w / n);
        Some((2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)))
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// A row-major 6×6 covariance (`float64[36]`), a fixed array: no length on the wire.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Covariance([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 float64")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<Covariance, A::Error> {
                let mut c = [0.0; 36];
                for (i, v) in c.iter_mut().enumerate() {
                    *v = a
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(c))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance,
}

/// `geometry_msgs/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    pub covariance: Covariance,
}

/// `geometry_msgs/Accel` (Twist's layout).
pub type Accel = Twist;

/// `geometry_msgs/AccelWithCovariance`.
pub type AccelWithCovariance = TwistWithCovariance;

/// `geometry_msgs/PoseWithCovarianceStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    pub header: Header,
    pub pose: PoseWithCovariance,
}

/// `geometry_msgs/TwistStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}

/// `std_msgs/ColorRGBA`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRgba {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trips_and_unset_quaternions_have_none() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            let back = Quaternion::from_yaw(yaw).yaw().unwrap_or(f64::NAN);
            assert!((back - yaw).abs() < 1e-12, "{yaw} -> {back}");
        }
        let zero = Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
        assert_eq!(zero.yaw(), None);
    }

    #[test]
    fn times_split_into_seconds_and_nanoseconds() {
        let t = Time::from_secs(1_350_000_000.25).unwrap_or_default();
        assert_eq!((t.sec, t.nanosec), (1_350_000_000, 250_000_000));
        assert!((t.as_secs() - 1_350_000_000.25).abs() < 1e-6);
        assert_eq!(Time::from_secs(f64::NAN), None);
        assert_eq!(Time::from_secs(1e12), None);
    }
}
