# The node set of `essg replay BAG` (online): perception and the global graph, fed with a bag's frames.
#   essg launch replay [predictor:=gcn|geometric|none]     (the nodes only: publish essg/frame yourself)
# Parameter files are relative to this file (the source tree; colcon --symlink-install keeps the
# installed copy pointing here); the offline replay reads the same files (essg_bringup/replay.py).
arguments:
  predictor: geometric        # gcn (needs share/essg_perception/models/lssg_gcn.pt) | geometric | none
  use_sim_time: 'false'
parameters:
  - {use_sim_time: $(arg use_sim_time)}
nodes:
  - package: essg_perception
    executable: perception
    parameters:
      - ../../../ros2_ws/params/perception.yaml
      - {predictor: $(arg predictor)}
  - package: essg_graph
    executable: global_graph
    parameters:
      - ../../../ros2_ws/params/global_graph.yaml
