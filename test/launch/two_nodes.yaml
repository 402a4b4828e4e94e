# launch file of the launcher tests
arguments:
  scene: FloorPlan1
  crash_after: '0.0'
parameters:
  - common.yaml
nodes:
  - name: echo_a
    cmd: [python3, ../nodes/param_echo.py]
    parameters:
      - {scene: $(arg scene), steps: 40}
  - name: echo_b
    cmd: [python3, ../nodes/param_echo.py]
    parameters:
      - {exit_after: $(arg crash_after), exit_code: 3}
