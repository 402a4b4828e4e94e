# Parameters of the perception node (essg_perception/perception_node.py); docs/perception.md explains them.
/**:
  ros__parameters:
    detector: relcls            # relcls (ground truth, RelCls), learned (the shipped SGGen detector: segments), segments, segnet, torchvision, onnx (docs/sggen.md)
    detector_weights: ''        # learned/segments: '' = share/essg_perception/models/sggen_segments.npz; segnet: '' = sggen_segnet.pt; torchvision/onnx: model file
    detector_class_map: ''      # torchvision/onnx: YAML/JSON model class index -> our label (config/coco_class_map.yaml)
    detector_runtime: auto      # segnet: auto (onnxruntime, else torch), onnxruntime or torch
    score_threshold: 0.15       # learned/torchvision/onnx: detections scoring below are dropped (Mask R-CNN: ~0.5)
    device: cpu                 # cpu (torchvision: also cuda[:N])
    instance_grouping: objectness  # segnet: objectness or class (docs/sggen.md)
    detector_threads: 1         # segnet/onnx: network threads (0 = runtime default; 1 is fastest for SegNet)
    compute_threads: 1          # torch / OpenCV / BLAS threads (0: one per core); replay uses the recorded value
    min_pixels: 50              # smallest instance that becomes an object (px), every detector
    predictor: gcn              # gcn (learned, shipped checkpoint), geometric (rules) or none
    gcn_checkpoint: ''          # '' = share/essg_perception/models/lssg_gcn.pt
    voxel_size: 0.03            # object clouds (m)
    max_depth: 10.0             # m
    min_points: 5               # objects with fewer cloud points are dropped
    depth_view_binning: 6       # the LSSG carries the depth binned 6x6 (global graph's negative evidence); 0: none
    publish_cloud: true         # semantic PointCloud2 on essg/semantic_cloud (only with subscribers)
    frame_reliability: reliable # reliable (lock-step) or best_effort (camera-rate robot streams)
    # the node around the pipeline (PerceptionNodeParams; docs/perception.md, "Frame accounting")
    status_period: 1.0          # s between frame counts on /diagnostics (also at once on a drop or step gap); 0: only those
    no_objects_warning: 10      # warn after this many frames in a row without any object; 0: never
    known_labels_only: true     # leave out instances with a label outside essg_graph.labels (that object only)
