# global_graph on a robot (over ros2_ws/params/global_graph.yaml): fuses every local graph as it
# comes; frame_id is set by config/robot.yaml (map_frame).
/**:
  ros__parameters:
    output_dir: ''                   # save_graph: '' = $ESSG_ROOT/out/graphs
