# The ESSG node graph on a robot: its own camera, pose and navigation stack, free-running.
#   essg launch robot [name:=value ...]                              (PyPI install; essg launch)
#   ros2 launch essg_bringup explore.launch.py [name:=value ...]     (full ROS install, docker/)
# Both read this file. docs/robot.md: topics, frames, parameters, recording and replay.
# Parameter files are relative to this file (the source tree; colcon --symlink-install keeps
# the installed copy pointing here): ros2_ws/params/<node>.yaml, then the robot's overrides in
# ros2_ws/params/robot/<node>.yaml, then the inline values below (the last one wins).
# Faults (docs/launch.md): every node death is reported; rgbd_sync, perception, global_graph (it
# resumes its persisted graph), the captioner and the recorder (into a new bag) are respawned.
arguments:
  # the robot's topics (default: a RealSense D4xx with colour-aligned depth and wheel odometry)
  color_topic: /camera/camera/color/image_raw
  depth_topic: /camera/camera/aligned_depth_to_color/image_raw
  camera_info_topic: /camera/camera/color/camera_info
  pose_topic: /odom
  pose_type: odometry               # 'odometry' (nav_msgs/Odometry) or 'pose' (geometry_msgs/PoseStamped)
  map_frame: odom                   # the frame of pose_topic's poses: the graph is built in it
  # the camera frame in the pose's child frame (base_link): the base_link -> camera_link joint of
  # the URDF, camera_convention body (x forward, y left, z up) or optical (z forward, x right, y down)
  camera_xyz: '[0.20, 0.0, 0.45]'   # m
  camera_rpy: '[0.0, 0.0, 0.0]'     # rad, roll pitch yaw
  camera_convention: body
  instances_topic: ''               # DetectionArray of an external detector (or the simulator's ground truth)
  predictor: gcn                    # perception's predicate predictor: gcn (trained checkpoint), geometric, none
  policy: ours                      # ours (trained checkpoint), frontier, random, ... (ros2_ws/params/policy.yaml)
  use_sim_time: 'false'             # true when replaying a bag with `ros2 bag play --clock`
  bag_dir: ''                       # recorder output directory ('' = $ESSG_ROOT/out/bags)
  bag_name: ''                      # '' = essg_<date>_<time>
parameters:
  - {use_sim_time: $(arg use_sim_time)}
nodes:
  - package: essg_perception
    executable: rgbd_sync
    respawn: true                   # stateless: it syncs the next colour/depth/pose set
    respawn_delay: 1.0
    respawn_max_retries: 3
    parameters:
      - ../../../ros2_ws/params/rgbd_sync.yaml
      - ../../../ros2_ws/params/robot/rgbd_sync.yaml
      - {color_topic: $(arg color_topic), depth_topic: $(arg depth_topic),
         camera_info_topic: $(arg camera_info_topic), pose_topic: $(arg pose_topic),
         pose_type: $(arg pose_type), frame_id: $(arg map_frame), instances_topic: $(arg instances_topic),
         camera_translation: $(arg camera_xyz), camera_rpy: $(arg camera_rpy),
         camera_convention: $(arg camera_convention)}
  - package: essg_perception
    executable: perception
    respawn: true
    respawn_delay: 1.0
    respawn_max_retries: 3
    parameters:
      - ../../../ros2_ws/params/perception.yaml
      - ../../../ros2_ws/params/robot/perception.yaml
      - {predictor: $(arg predictor)}
  - package: essg_graph
    executable: global_graph
    respawn: true                   # resumes its persisted graph (docs/fusion.md, "Persistence")
    respawn_delay: 1.0
    respawn_max_retries: 3
    parameters:
      - ../../../ros2_ws/params/global_graph.yaml
      - ../../../ros2_ws/params/robot/global_graph.yaml
      - {frame_id: $(arg map_frame)}
  - package: essg_policy
    executable: policy
    parameters:                     # its goals are in the frames' frame (map_frame)
      - ../../../ros2_ws/params/policy.yaml
      - ../../../ros2_ws/params/robot/policy.yaml
      - {policy: $(arg policy)}
  - package: essg_graph
    executable: captioner
    required: false                 # captions are a by-product: the graph goes on without them
    respawn: true
    respawn_delay: 1.0
    respawn_max_retries: 3
    parameters:
      - ../../../ros2_ws/params/captioner.yaml
  - package: essg_bringup
    executable: recorder
    compose: false              # --compose: the bag keeps its own process (a crash elsewhere cannot lose it)
    required: false                 # the graph goes on if the recorder stops (disk full, ...)
    # respawned into a new bag (the default bag_name '' is essg_<date>_<time>); with a fixed
    # bag_name the new recorder refuses to overwrite the old bag and stays stopped (reported)
    respawn: true
    respawn_delay: 1.0
    respawn_max_retries: 3
    parameters:
      - ../../../ros2_ws/params/recorder.yaml
      - ../../../ros2_ws/params/robot/recorder.yaml
      - {output_dir: $(arg bag_dir), bag_name: $(arg bag_name),
         topics: [$(arg color_topic), $(arg depth_topic), $(arg camera_info_topic), $(arg pose_topic),
                  /essg/frame, /essg/local_graph, /essg/global_graph, /essg/graph_update,
                  /essg/detections, /essg/goal, /essg/action, /essg/stop, /essg/caption, /essg/caption_delta,
                  /tf, /tf_static]}
