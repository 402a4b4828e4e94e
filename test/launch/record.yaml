# launch file of the recorder tests: a publisher and the recorder with the project's parameter file
arguments:
  out: /tmp/essg-record-test
nodes:
  - name: bag_publisher
    cmd: [python3, ../nodes/bag_publisher.py]
    parameters:
      - {count: 100000, rate: 30.0, wait: any}
  - package: essg_bringup
    executable: recorder
    parameters:
      - ../../ros2_ws/params/recorder.yaml
      - {output_dir: $(arg out), bag_name: bag, discovery_period: 0.2}
