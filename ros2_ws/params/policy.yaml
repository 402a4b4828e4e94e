# Parameters of the policy node (essg_policy/policy_node.py).
/**:
  ros__parameters:
    policy: ours              # ours | random | frontier ('frontier:0': nearest frontier) | lstm_act_pose | <variant>[:il|rl|il_rl|dagger|dagger_rl] | a .pt path
    models_dir: ''            # '' = share/essg_policy/models (the committed checkpoints)
    encoder: ''               # '' = <models_dir>/encoder.pt
    mode: lockstep            # lockstep (simulation) or free (robot: act on every new global graph)
    max_steps: 40             # the action of this step is a stop
    seed: 0                   # random policy: seed + episode number
    grid: 0.25                # move step (m) for the goal pose
    sample: false             # sample the learned policy instead of its most likely action
    min_steps: 0              # learned policies: a stop before this step is not taken (0: the policy decides; 35: ours v1)
    avoid_blocked: true       # learned policies: after a move that left the camera in place, not the same action again
    frontier_handover: 3      # learned policies: after 3 steps without progress the frontier explorer drives (0: never)
    frontier_handover_gain: 8 # the hand-over drives to the nearest frontier with 8 frontier cells within 1 m (0: the nearest)
    frontier_hold_stop: 0     # with the hand-over: no stop while a frontier of this many frontier cells is reachable (0: taken)
    frontier_handover_drive: 60 # the hand-over hands back after at most 60 steps (or at the first new node)
    input_timeout: 5.0        # s: warn (naming the missing topics) when a step's inputs stay incomplete this long; 0: never
    compute_threads: 1        # torch / OpenCV / BLAS threads (0: one per core); nodes share 2 cores: a 2nd thread spin-waits
