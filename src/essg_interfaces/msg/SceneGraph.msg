# A 3D semantic scene graph: the local graph of one frame (LSSG) or the global graph (GSSG).

std_msgs/Header header            # stamp of the frame it was built from; frame_id: map
uint32 episode                    # episode and step of the latest frame it contains
uint32 step
string scene                      # scene name when known
ObjectNode[] nodes
Relation[] edges
geometry_msgs/Pose camera_pose    # LSSG: the camera pose of its frame (map); GSSG: the latest one
sensor_msgs/PointCloud2 points    # LSSG: the observed points of its nodes in the map frame, fields
                                  # x, y, z (float32) and node_id (uint32, = ObjectNode.id);
                                  # the global graph aligns local objects by these points.
                                  # GSSG: empty by design (width 0; header set): the fused points stay in
                                  # global_graph (GetGraph, SaveGraph); viewers read essg/semantic_cloud
DepthView view                    # LSSG: the frame's binned depth, for the global graph's negative evidence
                                  # (empty, width 0, when perception sends none); GSSG: empty
