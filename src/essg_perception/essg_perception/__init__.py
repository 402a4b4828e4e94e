"""Detectors, RGB-D back-projection and the local scene graph predictor; the perception node."""
