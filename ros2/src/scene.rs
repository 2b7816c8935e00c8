//! The predicted people as a `foxglove.SceneUpdate`: [`tpose_scene`]'s, on a ROS 2 stamp.

pub use tpose_scene::{Person, SCENE_TOPIC, people};

use crate::msg::Time;

/// The scene of one answered frame, in `frame_id`, at the ROS 2 time `stamp`.
pub fn scene(stamp: Time, frame_id: &str, people: &[Person]) -> foxglove::schemas::SceneUpdate {
    let ts =
        foxglove::schemas::Timestamp::new(u32::try_from(stamp.sec).unwrap_or(0), stamp.nanosec);
    tpose_scene::scene(ts, frame_id, people)
}
