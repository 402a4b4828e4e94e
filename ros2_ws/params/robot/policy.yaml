# policy on a robot (over ros2_ws/params/policy.yaml): free-running. It acts on every new global graph
# (global_graph's publish_period: twice a second on a robot) with the latest frame and local graph and
# publishes its next viewpoint as a geometry_msgs/PoseStamped goal (essg/goal, in the frames' map
# frame, for Nav2 or any planner), the discrete action (essg/action, essg_interfaces/NavAction) for
# robots that take them, and the stop decision (essg/stop, std_msgs/Bool, latched).
/**:
  ros__parameters:
    mode: free
    # between two graphs the robot may still be on its way to the last goal: a camera that has not
    # moved yet says nothing about a blocked move here
    avoid_blocked: false
