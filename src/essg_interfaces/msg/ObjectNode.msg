# An object of a scene graph, located in 3D.

uint32 id                         # node id, unique within its graph (stable across steps in the global graph)
string label                      # current class: argmax of the class score distribution
float32 score                     # normalised score of `label` in the distribution, in [0, 1]
string[] class_labels             # class score distribution (sparse): classes with a non-zero score
float32[] class_scores            # accumulated score of each class in class_labels (not normalised)
geometry_msgs/Point center        # axis-aligned 3D box in the graph's frame (map), metres
geometry_msgs/Vector3 size        # box extent along x, y, z, metres
uint32 num_points                 # points of the object's fused point cloud
uint32 num_viewpoints             # distinct viewpoints (position x heading) that observed it (eq. 3)
uint32[] observed_steps           # steps at which it was observed (local graph: the current step)
