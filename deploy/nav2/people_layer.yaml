# Nav2: tpose's predicted people as an obstacle layer of the local costmap. Merge into your
# nav2_params.yaml; the bridge publishes the cloud once `cloud_topic` is set:
#   TPOSE_ROS2__CLOUD_TOPIC=/tpose/people_cloud  (and TPOSE_ROS2__CLOUD_HORIZON_S=2.0)
# The cloud holds, per person and predicted step up to the horizon, points over the step's 2σ
# region at z = 0.85 m, in the tracker's frame (Nav2 transforms it into the costmap's).
# Not run here: no ROS 2 installs on the machine this was written on; the cloud itself is
# checked by an independent DDS peer (ros2/tests/interop.rs).
local_costmap:
  local_costmap:
    ros__parameters:
      plugins: ["voxel_layer", "tpose_people_layer", "inflation_layer"]
      tpose_people_layer:
        plugin: "nav2_costmap_2d::ObstacleLayer"
        enabled: true
        observation_sources: tpose_people
        # A predicted region is not an obstacle a sensor sees: its cells are cleared when the
        # people move on, by this source's own clearing, which traces from the cloud's origin.
        tpose_people:
          topic: /tpose/people_cloud
          data_type: "PointCloud2"
          marking: true
          clearing: true
          min_obstacle_height: 0.0
          max_obstacle_height: 2.0
          obstacle_max_range: 10.0
          raytrace_max_range: 12.0
          observation_persistence: 0.0
          expected_update_rate: 0.0
          inf_is_valid: false
