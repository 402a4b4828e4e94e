/**:
  ros__parameters:
    use_sim_time: true
    steps: 7
