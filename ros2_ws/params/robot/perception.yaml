# perception on a robot (over ros2_ws/params/perception.yaml): frames arrive at camera rate from
# rgbd_sync (no lock-step).
/**:
  ros__parameters:
    frame_reliability: best_effort   # keep up with the camera: a frame it cannot take in time is skipped
    publish_cloud: true              # only built when something subscribes to essg/semantic_cloud
    # A robot has no ground-truth instances, so RelCls has nothing to read: use the learned detector
    # (SGGen) once it is trained, or give rgbd_sync an external detector's DetectionArray
    # (instances_topic): RelCls then reads its masks and labels.
    detector: relcls
