# global_graph on a robot (over ros2_ws/params/global_graph.yaml): fuses every local graph as it
# comes; frame_id is set by config/robot.yaml (map_frame).
/**:
  ros__parameters:
    output_dir: ''                   # save_graph: '' = $ESSG_ROOT/out/graphs
    # the full graph and its markers at most twice a second: building and sending the markers of a
    # graph of ~50 nodes and ~500 edges takes ~75 ms, more than a 15 Hz camera period. Every local
    # graph is still fused and its essg/graph_update sent at once.
    publish_period: 0.5
    # hold up to 2 s of a 15 Hz camera while a fusion step or the machine is slow: nothing is skipped
    queue_depth: 30
    # the whole snapshot of the graph (docs/fusion.md, Persistence) about every 2 s at 15 Hz; the local
    # graphs in between go on the journal (journal: true, the default), so a crash loses none
    state_every: 30
