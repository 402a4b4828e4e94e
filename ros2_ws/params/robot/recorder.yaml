# recorder on a robot (over ros2_ws/params/recorder.yaml): the robot's input topics and the graph's
# outputs (listed in config/robot.yaml), so `essg bag` / replay can re-run perception on them.
recorder:
  ros__parameters:
    qos_depth: 100
    status_period: 30.0
