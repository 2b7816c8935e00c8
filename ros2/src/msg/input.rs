//! What people trackers publish: `spencer_tracking_msgs/TrackedPersons` (SPENCER, pedsim_ros and
//! their ROS 2 ports) and `people_msgs/People` (the ROS `people` stack, leg trackers).

use serde::{Deserialize, Serialize};

use super::{Duration, Header, Point, PoseWithCovariance, RosType, TwistWithCovariance};

/// `spencer_tracking_msgs/TrackedPerson`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackedPerson {
    pub track_id: u64,
    pub is_occluded: bool,
    pub is_matched: bool,
    pub detection_id: u64,
    pub age: Duration,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

/// `spencer_tracking_msgs/TrackedPersons`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackedPersons {
    pub header: Header,
    pub tracks: Vec<TrackedPerson>,
}

impl RosType for TrackedPersons {
    const PACKAGE: &'static str = "spencer_tracking_msgs";
    const NAME: &'static str = "TrackedPersons";
}

/// `people_msgs/Person`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Person {
    pub name: String,
    pub position: Point,
    pub velocity: Point,
    pub reliability: f64,
    pub tagnames: Vec<String>,
    pub tags: Vec<String>,
}

/// `people_msgs/People`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct People {
    pub header: Header,
    pub people: Vec<Person>,
}

impl RosType for People {
    const PACKAGE: &'static str = "people_msgs";
    const NAME: &'static str = "People";
}
