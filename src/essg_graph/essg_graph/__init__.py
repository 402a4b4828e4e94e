"""The global scene graph: fusion of local graphs (paper section 4), metrics, and the global_graph node."""
