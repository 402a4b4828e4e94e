# Parameters of the rgbd_sync node (essg_perception/rgbd_sync_node.py; docs/robot.md explains them).
# The defaults read the simulator's standard topics; ros2_ws/params/robot/*.yaml has robot examples.
#   rgbd_sync --ros-args --params-file ros2_ws/params/rgbd_sync.yaml
/**:
  ros__parameters:
    # inputs (sensor-data QoS); relative names follow the node's namespace
    color_topic: camera/color/image_raw         # sensor_msgs/Image rgb8 | bgr8 | rgba8 | bgra8
    depth_topic: camera/depth/image_raw         # sensor_msgs/Image 16UC1 (mm) | 32FC1 (m), registered to colour
    camera_info_topic: camera/color/camera_info # sensor_msgs/CameraInfo of the colour image
    pose_topic: camera/pose                     # a pose at about camera rate (type: pose_type)
    pose_type: pose                             # 'pose' | 'odometry' | 'pose_cov' (PoseWithCovarianceStamped)
    instances_topic: ''                         # essg_interfaces/DetectionArray (simulation/test aid); '' = off
    output_topic: essg/frame                    # essg_interfaces/RGBDFrame, reliable, depth 5
    input_reliability: best_effort              # 'best_effort' (sensor data) | 'reliable'
    input_depth: 5                              # history depth of the input subscriptions
    # synchronisation
    camera_info_mode: sync       # 'sync' (matched by stamp) | 'latest' (drivers that publish it once)
    slop: 0.025                  # s; keep it below half the camera period (33 ms at 15 Hz)
    queue_size: 10               # messages kept per stream
    max_delay: 0.5               # s a colour image waits for partners (stamp time; wall time without input)
    jump_back: 1.0               # s a stamp may go back on a topic before the synchroniser (and /tf buffer) restart; 0: never
    gap_factor: 0.8              # a partner's next stamp >= last + 0.8 x its shortest recent gap: no waiting a period; 0: wait
    # frames: the camera frame in the pose's child frame (URDF joint numbers). The default takes the
    # pose as the optical frame itself (the simulator's camera/pose).
    frame_id: map                # pose messages must be in this frame
    camera_translation: [0.0, 0.0, 0.0]   # m
    camera_rpy: [0.0, 0.0, 0.0]           # rad, roll pitch yaw
    camera_convention: optical            # 'optical' (z fwd, x right, y down) | 'body' (x fwd, y left, z up)
    camera_mount: auto                    # 'auto': the mount from /tf_static + /tf when published, else the
                                          # parameters above; 'tf': TF only; 'parameters'
    base_frame: base_link                 # the pose's child frame for TF when the pose message names none
    # what every frame carries
    episode: 0
    scene: ''
    stats_period: 10.0           # s between status lines; 0: none
