# rgbd_sync on a robot (over ros2_ws/params/rgbd_sync.yaml). Example: a RealSense D435 whose
# camera_link sits 0.20 m ahead of and 0.45 m above base_link, looking straight ahead, with
# wheel odometry (base_link in odom) as the pose. Replace the mount with your URDF's numbers
# (the base_link -> camera_link joint), or give the optical frame's pose directly (pose_type
# pose, zero mount, camera_convention optical). Topic names come from config/robot.yaml's arguments.
/**:
  ros__parameters:
    pose_type: odometry
    camera_info_mode: sync        # RealSense publishes camera_info with every image
    slop: 0.025                   # s; half a period at 15 Hz is 0.033
    max_delay: 0.5
    queue_size: 10
    camera_translation: [0.20, 0.0, 0.45]   # m, camera_link in base_link
    camera_rpy: [0.0, 0.0, 0.0]             # rad (a camera tilted 15 deg down: [0.0, 0.26, 0.0])
    camera_convention: body                 # camera_link: x forward, y left, z up
    input_reliability: best_effort
    input_depth: 5
