# Parameters of the global_graph node (essg_graph/global_graph_node.py); docs/fusion.md explains them.
# ROS 2 parameter-file format: ros2_ws/install/essg_graph/lib/essg_graph/global_graph --ros-args --params-file <this>
/**:
  ros__parameters:
    frame_id: map                 # frame of every box and point; LSSGs in another frame are dropped
    output_dir: ''                # save_graph: relative/empty paths go here ('' = $ESSG_ROOT/out/graphs)
    queue_depth: 5                # local graphs held while fusing (reliable, keep-last)
    state_dir: ''                 # snapshot of the graph, resumed at start ('' = $ESSG_STATE_DIR/<node> when set,
                                  # as essg launch does, else none); docs/fusion.md, Persistence
    state_every: 20               # whole snapshot after every N fused local graphs, at a new graph and at shutdown
    journal: true                 # ... and each fused local graph in between on a journal (before publishing)
    publish_period: 0.0           # s; >0: global_graph + graph_markers at most this often (every step is still
                                  # fused and its graph_update sent); 0: after every step (lock-step)
    markers:
      edges: true                 # an arrow per edge in essg/graph_markers
      edge_labels: true           # the predicate at each arrow
      text_size: 0.1              # metres
      full_every: 20              # every N-th array is the whole graph (the others: what changed that step);
                                  # a joining subscriber and a new graph get one at once; 1: always whole, 0: only then
    fusion:                       # essg_graph.fusion.FusionParams
      # an object aligns with a node when at least this fraction of its points lies inside the node's
      # box grown by box_margin (symmetric mode: or this fraction of the node's points inside the
      # object's box)
      alignment_threshold: 0.3
      # 'paper': rank and threshold by the object-in-node fraction only; 'symmetric': also measure the
      # node-in-object fraction, rank by the product of both and require both to reach
      # min_reverse_fraction (keeps a small object from aligning with a large node that merely contains
      # it)
      alignment: 'symmetric'
      # symmetric mode: the smaller of the two fractions must reach this
      min_reverse_fraction: 0.05
      # metres added on every side of boxes when counting points inside
      box_margin: 0.05
      # metres; edge of the voxels of the per-node point set (one point per voxel)
      voxel_size: 0.03
      # bound on the point set of a node; beyond it the node voxel grows by 1.5x until it fits
      max_points_per_node: 2000
      # a local object with more points is subsampled (every k-th point) before it joins a node's point
      # set; 0 = use all points. The vote always counts all points
      max_points_per_object: 300
      # point fractions are measured on at most this many points of an object or node (every k-th point;
      # 256 points: +-3 % on a fraction); 0 = all points
      alignment_points: 256
      # an unaligned local object with fewer points is dropped instead of becoming a new node
      min_points_new_node: 10
      # percent of a node's points cut at each end of each axis for its robust box (0 = min/max)
      box_percentile: 1.0
      # what a local edge adds to its predicate distribution: 'score' (the predictor's score) or 'unit'
      # (1 per observation)
      edge_vote: 'score'
      # a node absorbs another node of the same label when this fraction of either one's points lies
      # inside the other's box and they were never observed in the same frame; 0 = never
      merge_containment: 0.8
      # ... and when they were observed in the same frame, at this fraction (a learned detector's fragments
      # of one object are seen together; 0 = never, as before; 0.8 chosen on validation, docs/fusion.md)
      merge_co_observed: 0.8
      # ... and a node of another label when their class distributions overlap this much (sum of the
      # smaller normalised score per class; a learned detector's fragments of one object carry two labels);
      # 0 = the same label only; 0.3 chosen on validation (docs/fusion.md)
      merge_label_overlap: 0.3
      # metres; cell edge of the spatial index over node boxes
      index_cell: 1.0
      # reject local graphs with labels or predicates outside essg_graph.labels
      validate_labels: true
      # existence belief (docs/fusion.md): a node is published once its evidence reaches existence_confirm;
      # each aligned detection adds existence_hit x its score (one RelCls detection confirms), each frame
      # whose depth view shows the node (in view, unoccluded, >= visibility_min_pixels) without a detection
      # of it removes existence_miss; at existence_remove the node is removed (REMOVE on the wire)
      existence_confirm: 0.7               # chosen on validation with the segment detector v2 (docs/fusion.md)
      existence_hit: 1.0
      existence_miss: 0.5
      existence_remove: -1.0
      existence_max: 4.0
      # a confirmed node is published only while its label's share of its class scores is at least this
      # (0 = always; 0.4 on validation: precision 0.57 -> 0.63 for ours, F1 about the same; docs/fusion.md)
      label_confirm: 0.0
      # a confirmed node is published only while the node verifier (a model of its detections, votes,
      # size and label, fitted for one detector: essg detector verifier) gives it at least
      # verifier_threshold. '' = none (the default, for RelCls: ground-truth masks); segments = the
      # shipped verifier of the learned (segment) detector: set it with detector: learned (essg demo and
      # essg evaluate do: on held-out validation floorplans +0.03 SGGen F1_node; docs/fusion.md); or a .npz file
      node_verifier: ''
      verifier_threshold: 0.3        # 0.3: the best SGGen F1 (detector v3); 0.5: far fewer false nodes, less recall
      visibility_min_pixels: 100
      visibility_min_fraction: 0.5
      visibility_tolerance: 0.08
      visibility_detected_tolerance: 0.02   # m: a nearer point of an object detected in the frame occludes
      visibility_max_depth: 6.0
