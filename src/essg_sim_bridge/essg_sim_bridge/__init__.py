"""Embedded simulator on the iTHOR layouts (Open3D ray casting), the AI2-THOR adapter and the sim_bridge node."""
