# What one fusion step changed in the global scene graph.

std_msgs/Header header            # stamp of the fused local graph
uint32 episode
uint32 step
NodeOperation[] node_operations
EdgeOperation[] edge_operations
