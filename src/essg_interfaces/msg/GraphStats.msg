# The global graph's counts after each fused local graph (essg/graph_stats): for plots and monitoring.

std_msgs/Header header            # the stamp of the fused local graph; frame_id: map
uint32 episode
uint32 step
uint32 nodes                      # published (confirmed) nodes
uint32 edges                      # published edges
uint32 candidates                 # nodes held but not confirmed yet (existence evidence below the threshold)
uint32 removed                    # nodes removed by this step (missed too often, or merged)
float32 fusion_ms                 # time the fusion of this step took
uint64 local_graphs_fused         # since the node started
uint64 local_graphs_dropped       # malformed, stale or in another frame: logged and dropped
