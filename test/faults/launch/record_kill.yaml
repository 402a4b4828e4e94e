# launch file of the recorder kill test: a publisher and the recorder (required, as in the demo)
arguments:
  out: /tmp/essg-record-kill
nodes:
  - name: bag_publisher
    cmd: [python3, ../../nodes/bag_publisher.py]
    parameters:
      - {count: 100000, rate: 30.0, wait: any}
  - package: essg_bringup
    executable: recorder
    required: true
    parameters:
      - ../../../ros2_ws/params/recorder.yaml
      - {output_dir: $(arg out), bag_name: bag, discovery_period: 0.2, flush_period: 0.2}
