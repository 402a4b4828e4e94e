# A 3D semantic scene graph: the local graph of one frame (LSSG) or the global graph (GSSG).

std_msgs/Header header            # stamp of the frame it was built from; frame_id: map
uint32 episode                    # episode and step of the latest frame it contains
uint32 step
string scene                      # scene name when known
ObjectNode[] nodes
Relation[] edges
