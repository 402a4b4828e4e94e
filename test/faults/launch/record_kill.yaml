# launch file of the recorder kill tests: a publisher and the recorder (by default required, as in
# the demo; respawn:=true required:=false bag:= is the robot's recorder: a new bag per respawn)
arguments:
  out: /tmp/essg-record-kill
  bag: bag
  required: 'true'
  respawn: 'false'
nodes:
  - name: bag_publisher
    cmd: [python3, ../../nodes/bag_publisher.py]
    parameters:
      - {count: 100000, rate: 30.0, wait: any}
  - package: essg_bringup
    executable: recorder
    required: $(arg required)
    respawn: $(arg respawn)
    respawn_delay: 1.0
    parameters:
      - ../../../ros2_ws/params/recorder.yaml
      - {output_dir: $(arg out), bag_name: $(arg bag), discovery_period: 0.2, flush_period: 0.2}
