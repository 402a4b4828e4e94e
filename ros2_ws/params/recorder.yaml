# Parameters of the recorder node (essg_bringup/recorder): the graph's topics into a rosbag2 MCAP bag.
#   recorder --ros-args --params-file ros2_ws/params/recorder.yaml -p bag_name:=episode_01
recorder:
  ros__parameters:
    output_dir: ''                 # empty: $ESSG_ROOT/out/bags (git-ignored)
    bag_name: ''                   # empty: essg_<date>_<time>; an existing bag is never overwritten
    # topics: [/essg/frame, /essg/local_graph, /essg/global_graph]   # default: every topic, re-scanned
    exclude_topics: [/rosout, /parameter_events]   # all-topics mode only; names or regular expressions
    qos_overrides_path: ''         # YAML {topic: {reliability, durability, depth, history}}
    qos_depth: 100                 # keep-last depth of every subscription
    discovery_period: 1.0          # s between scans for new topics
    max_backlog_mb: 2048.0         # write-queue bound; beyond it messages are dropped and counted
    flush_period: 1.0              # s between chunk writes to disk: what a SIGKILL of the recorder can lose
    status_period: 10.0            # s between status log lines; 0: none
    storage: mcap
    compression: none              # MCAP chunk compression: none | zstd | lz4
    executor: events               # events (rclpy's EventsExecutor, ~60 % less CPU) | single (SingleThreadedExecutor)
    use_sim_time: false            # true: bag timestamps are sim time (/clock) at reception
