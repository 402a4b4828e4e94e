"""The essg command line, the process launcher, the MCAP recorder, replay and evaluation,
launch files and parameters."""
