# Parameters of the sim_bridge node (ROS 2 parameter-file format). Every parameter is declared
# with this default and a description in essg_sim_bridge/sim_bridge_node.py.
/**:
  ros__parameters:
    backend: embedded          # embedded (Open3D ray casting on iTHOR layouts) or ai2thor
    scene: FloorPlan26         # scene of auto_reset and of resets that leave the scene empty
    random_start: true         # auto_reset: random reachable start drawn with seed ...
    seed: 0
    start_x: 0.0               # ... or this start pose (map, snapped to the 0.25 m grid / 90 deg)
    start_y: 0.0
    start_yaw: 0.0
    start_snap_distance: 0.5   # m: a requested start (reset_episode, auto_reset) snaps to a reachable cell only this near
    width: 300                 # image size (px)
    height: 300
    fov_deg: 90.0              # vertical field of view (deg)
    camera_height: 1.5         # above the floor (m)
    camera_pitch_deg: 0.0      # positive looks down
    agent_radius: 0.2          # collision radius (m)
    max_steps: 40              # actions per episode
    resend_timeout: 2.0        # resend the current frame after this many s without an action (0: never)
    first_resend_timeout: 0.5  # an episode's first frame is resent sooner: a node just started may have missed it
    step_period: 0.1           # sim time per step (s)
    auto_reset: false          # start an episode as soon as essg/frame has a subscriber
    publish_clock: true
    frame_id: map
    camera_frame: camera_optical     # optical frame (/tf_static: base_link -> camera_link -> camera_optical)
    camera_link_frame: camera_link
    base_frame: base_link            # /tf: map -> base_link
    render_threads: 0          # 0: all cores
