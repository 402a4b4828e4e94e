# launch file of the fault tests: a respawned required node and a plain optional one
nodes:
  - name: steady
    cmd: [python3, ../../nodes/param_echo.py]
    respawn: true
    respawn_delay: 0.2
    respawn_max_retries: 1
  - name: helper
    cmd: [python3, ../../nodes/param_echo.py]
    required: false
