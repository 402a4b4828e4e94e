# policy on a robot: free-running. It publishes its next viewpoint as a geometry_msgs/PoseStamped
# goal (essg/goal, for Nav2 or any planner), its discrete action (essg/action) for robots that
# take them, and its stop decision. The policy node's own parameters are in ros2_ws/params/policy.yaml.
/**:
  ros__parameters:
    mode: free_running
