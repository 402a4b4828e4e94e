# The demo's node set: one simulated episode end to end, every node its own process.
#   essg demo [--scene FloorPlan26 --seed 0 --policy auto]      (starts this, drives the episode, writes the report)
#   essg launch demo [name:=value ...]                          (only the nodes: reset an episode yourself)
# Parameter files are relative to this file (the source tree; colcon --symlink-install keeps the
# installed copy pointing here): ros2_ws/params/<node>.yaml, then the inline values below (the last
# one wins). docs/demo.md explains the arguments; `essg demo` chooses policy and predictor for you
# (the trained checkpoints when installed, else the frontier baseline and the geometric rules).
# Faults (docs/launch.md): every node death is reported. perception, global_graph (it resumes its
# persisted graph) and the captioner are respawned; sim_bridge and the policy hold the episode
# (the agent, the step, the policy's memory), so their death ends the launch, as the recorder's does.
arguments:
  scene: FloorPlan26          # held-out test floorplan (split test: FloorPlan26-30, 226-230, ...)
  seed: '0'                   # seed of the random start (auto_reset) and of the random policy
  policy: frontier            # ours | frontier | random | <variant>[:il|rl|il_rl|dagger|dagger_rl] | a .pt path
  predictor: geometric        # gcn (needs share/essg_perception/models/lssg_gcn.pt) | geometric | none
  detector: relcls            # relcls (ground-truth masks, RelCls) | learned (the SGGen detector) | torchvision | onnx
  node_verifier: ''           # global_graph's node verifier: '' (none) | segments (the learned detector's) | a .npz
  max_steps: '40'             # the episode's step budget (sim_bridge and policy)
  width: '300'                # image size (px)
  height: '300'
  resend_timeout: '2.0'       # sim_bridge resends the current frame after this many s without an action
  auto_reset: 'false'         # true: sim_bridge starts the episode by itself (for essg launch demo)
  use_sim_time: 'true'        # nodes on /clock (sim time = frames x 0.1 s): every stamp on one time base;
                              # the recorder's bag timestamps stay on wall time
  bag_dir: ''                 # recorder output directory ('' = $ESSG_ROOT/out/bags)
  bag_name: ''                # '' = essg_<date>_<time>; an existing bag is never overwritten
parameters:
  - {use_sim_time: $(arg use_sim_time)}
nodes:
  - package: essg_sim_bridge
    executable: sim_bridge
    # no respawn: a new sim_bridge would not know the running episode (agent, step, sim time)
    parameters:
      - ../../../ros2_ws/params/sim_bridge.yaml
      - {scene: $(arg scene), seed: $(arg seed), random_start: true, auto_reset: $(arg auto_reset),
         max_steps: $(arg max_steps), width: $(arg width), height: $(arg height),
         resend_timeout: $(arg resend_timeout)}
  - package: essg_perception
    executable: perception
    # stateless per frame: sim_bridge resends the current frame (resend_timeout) to the new one
    respawn: true
    respawn_delay: 1.0
    respawn_max_retries: 3
    parameters:
      - ../../../ros2_ws/params/perception.yaml
      - {predictor: $(arg predictor), detector: $(arg detector)}
  - package: essg_graph
    executable: global_graph
    # resumes the graph it persisted in the launch's state directory (docs/fusion.md, "Persistence")
    respawn: true
    respawn_delay: 1.0
    respawn_max_retries: 3
    parameters:
      - ../../../ros2_ws/params/global_graph.yaml
      - {fusion.node_verifier: $(arg node_verifier)}
  - package: essg_policy
    executable: policy
    # no respawn: the learned policy's memory (LSTM state) of the episode is not persisted
    parameters:
      - ../../../ros2_ws/params/policy.yaml
      - {policy: $(arg policy), max_steps: $(arg max_steps), seed: $(arg seed), mode: lockstep}
  - package: essg_graph
    executable: captioner
    required: false             # captions are a by-product: the episode goes on without them
    respawn: true               # starts again from the latched global graph
    respawn_delay: 1.0
    respawn_max_retries: 3
    parameters:
      - ../../../ros2_ws/params/captioner.yaml
      # one caption_delta per captioned step (empty when nothing new): `essg demo` waits for the last one
      - {publish_empty_deltas: true}
  - package: essg_bringup
    executable: recorder
    compose: false              # --compose: the bag keeps its own process (a crash elsewhere cannot lose it)
    # the bag is the demo's record of the whole episode: when the recorder dies the launch ends
    # (exit 128 + signal); its bag reads up to the last flushed chunk (docs/recording.md)
    required: true
    parameters:
      - ../../../ros2_ws/params/recorder.yaml
      # every topic; bag timestamps are receive times on the wall clock even under use_sim_time,
      # so the per-node timings of the report can be read from the bag (header stamps keep sim time)
      - {output_dir: $(arg bag_dir), bag_name: $(arg bag_name), use_sim_time: false, discovery_period: 0.2,
         status_period: 0.0}
