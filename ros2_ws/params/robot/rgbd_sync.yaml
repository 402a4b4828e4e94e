# rgbd_sync on a robot (over ros2_ws/params/rgbd_sync.yaml). Topics, the map frame and the camera
# mount come from config/robot.yaml's launch arguments (default: a RealSense D4xx whose camera_link
# sits 0.20 m ahead of and 0.45 m above base_link, with wheel odometry as the pose).
/**:
  ros__parameters:
    camera_info_mode: sync        # RealSense publishes camera_info with every image; 'latest' for latched ones
    slop: 0.025                   # s; half a period at 15 Hz is 0.033
    max_delay: 0.5
    queue_size: 10
    input_reliability: best_effort
    input_depth: 5
