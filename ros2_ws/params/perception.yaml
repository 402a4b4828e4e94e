# Parameters of the perception node (essg_perception/perception_node.py); docs/perception.md explains them.
/**:
  ros__parameters:
    detector: relcls            # relcls: ground-truth instances of the frame (simulation)
    min_pixels: 50              # RelCls: smallest visible instance that becomes an object (px)
    predictor: gcn              # gcn (learned, shipped checkpoint), geometric (rules) or none
    gcn_checkpoint: ''          # '' = share/essg_perception/models/lssg_gcn.pt
    voxel_size: 0.03            # object clouds (m)
    max_depth: 10.0             # m
    min_points: 5               # objects with fewer cloud points are dropped
    publish_cloud: true         # semantic PointCloud2 on essg/semantic_cloud (only with subscribers)
    frame_reliability: reliable # reliable (lock-step) or best_effort (camera-rate robot streams)
