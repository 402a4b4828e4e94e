# perception on a robot: frames arrive at camera rate from rgbd_sync (no lock-step).
/**:
  ros__parameters:
    frame_reliability: best_effort   # keep up with the camera: a frame it cannot take in time is skipped
    # a robot has no ground-truth instances: RelCls cannot run. Use the learned detector (SGGen)
    # once it is trained, or feed an external detector's DetectionArray to rgbd_sync's instances_topic
    # (then 'relcls' works on its masks).
    detector: relcls
    predictor: gcn
