# Parameters of feeler_node (private, ~name). The system itself is described
# by the feeler config file given as ~config (the file `feeler --config` takes);
# ~set overrides keys of it as `feeler --set` does.
set: []                      # e.g. ["contact.on_sigma=5.0"]
frame_id: world              # frame of the published points and poses
topic_haptic: /data_opencm
topic_motor: /motor_position
topic_mocap: /qualisys/bluerov2/pose
topic_imu: /bluerov2/imu
topic_depth: /bluerov2/depth
use_window: true             # sliding-window estimator for ~pose (needs the IMU)
carve_free_space: true       # free space along the rod into map.bt
map_rate_hz: 1.0             # ~map (latched) publishing rate
pose_rate_hz: 50.0           # ~pose and ~markers publishing rate
stale_after_s: 0.5           # a stream silent this long is reported stale
map_dir: feeler_map          # where ~save_map writes map.pcd, surface.ply, map.bt
