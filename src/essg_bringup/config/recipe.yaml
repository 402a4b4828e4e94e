# The recipe of what ships: every stage of `essg reproduce`, with the settings that made the
# committed checkpoints and the README's tables (README "Results", docs/policy.md, docs/sggen.md).
# `essg reproduce` runs the stages in this order, then the tables; each one is resumable (its
# outputs are kept under --data and skipped when present), and `--only NAME` runs one of them.
# `--quick` applies the `quick:` section: a few scenes and tiny budgets, to prove the chain runs.

scenes:                 # a split of essg_sim_bridge.scenes, a list of scene names, or generated houses
  train: train
  val: val
  test: test
  train_houses: {houses: train, count: 10}   # House_train_0 .. 9 (docs/houses.md)
  val_houses: {houses: val, count: 5}
  test_houses: {houses: test, count: 5}
  detector_houses: {houses: train, count: 60}  # House_train_0 .. 59: the detector v3's class models (docs/sggen.md)

stages:
  # viewpoint cache, encoder, GCN, demonstrations (docs/policy.md, "Training on this machine")
  - {name: cache, run: cache, splits: [train, val, test], render_threads: 0, size: 300}
  - {name: encoder, run: encoder, epochs: 4, stride: 2}
  - {name: features, run: features, splits: [train, val, test]}
  - {name: gcn, run: gcn, epochs: 6, stride: 3}
  - {name: edges, run: edges, splits: [train, val, test], predictors: [gcn, geometric]}
  - {name: demos, run: demos, splits: [train, val], per_scene: 10}
  # multi-room houses (docs/houses.md): generated, then cached as the rooms are
  - {name: houses, run: houses, splits: [train_houses, val_houses, test_houses, detector_houses]}
  - {name: house_cache, run: cache, splits: [train_houses, val_houses, test_houses], render_threads: 0, size: 300}
  - {name: house_features, run: features, splits: [train_houses, val_houses, test_houses]}
  - {name: house_edges, run: edges, splits: [train_houses, val_houses, test_houses], predictors: [gcn, geometric]}
  # policies: ours, the baselines, the Table 2 inputs and the Table 3 training variants
  # ours (v2): + the egocentric map, 15 epochs of cloning, 5 DAgger rounds, 75 PPO updates with a step cost;
  # ours_c0.01 the same with a lower step cost (more steps, higher F1; committed beside it)
  - {name: ours, run: policy, variant: lssg_gssg_map, il: true, rl: true, il_epochs: 15, dagger_rounds: 5, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.015}
  - {name: ours_c0.01, run: policy, variant: lssg_gssg_map, il: true, rl: true, il_epochs: 15, dagger_rounds: 5, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.01}
  # ours_houses: ours + 3 DAgger rounds and 75 PPO updates on the rooms and the 10 train houses, the step cost per budget
  - {name: ours_houses, run: policy, variant: lssg_gssg_map, init: policy_lssg_gssg_map_dagger_ppo_c0.015.pt, tag: v2dagger3, houses: train_houses, val_houses: val_houses, il: true, rl: true, dagger_rounds: 3, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.015, rl_cost_per_budget: true}
  - {name: ours_fact, run: policy, variant: lssg_gssg_map_fact, il: true, rl: false, il_epochs: 15, dagger_rounds: 5}
  # ours's fine-tune with the frontier hand-over in the loop (tried, not shipped: docs/policy.md)
  - {name: ours_ho, run: policy, variant: lssg_gssg_map, il: true, rl: true, il_epochs: 15, dagger_rounds: 5, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.015, rl_handover: true}
  # the same with the step cost on the network's own steps only (--rl-cost-own-steps: it hands over rather than stops)
  - {name: ours_hofree, run: policy, variant: lssg_gssg_map, il: true, rl: true, il_epochs: 15, dagger_rounds: 5, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.015, rl_handover: true, rl_cost_own_steps: true}
  - {name: ours_v1, run: policy, variant: lssg_gssg, il: true, rl: true, il_epochs: 30, dagger_rounds: 8, rl_updates: 150}
  - {name: ours_dagger3, run: policy, variant: lssg_gssg, tag: dagger3, il: true, rl: true, il_epochs: 30, dagger_rounds: 3, rl_updates: 150}
  - {name: ours_dagger5, run: policy, variant: lssg_gssg, tag: dagger5, il: true, rl: true, il_epochs: 30, dagger_rounds: 5, rl_updates: 150}
  - {name: lssg_gssg_il_rl, run: policy, variant: lssg_gssg, il: true, rl: true, il_epochs: 30, rl_updates: 200}
  - {name: lssg_gssg_rl, run: policy, variant: lssg_gssg, il: false, rl: true, rl_updates: 200}
  - {name: lstm_act_pose, run: policy, variant: lstm_act_pose, il: true, rl: true, il_epochs: 30, rl_updates: 200}
  - {name: lstm_act_pose_dagger, run: policy, variant: lstm_act_pose, il: true, rl: false, il_epochs: 30, dagger_rounds: 5}
  # the baselines with ours v2's fine-tune: LSTM+Act+Pose after its 5 DAgger rounds; PPO+Map (the paper's: RGB + action + map, PPO alone)
  - {name: lstm_act_pose_ppo, run: policy, variant: lstm_act_pose, il: true, rl: true, il_epochs: 30, dagger_rounds: 5, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.015}
  - {name: ppo_map, run: policy, variant: baseline_map, il: false, rl: true, rl_updates: 300, rl_algorithm: ppo}
  # the Table 2 inputs with ours v2's recipe (their DAgger checkpoints are those of baseline_dagger / ours_dagger5)
  - {name: baseline_ppo, run: policy, variant: baseline, il: true, rl: true, il_epochs: 30, dagger_rounds: 5, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.015}
  - {name: gssg_ppo, run: policy, variant: gssg, il: true, rl: true, il_epochs: 30, dagger_rounds: 5, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.015}
  - {name: lssg_ppo, run: policy, variant: lssg, il: true, rl: true, il_epochs: 30, dagger_rounds: 5, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.015}
  - {name: lssg_gssg_ppo, run: policy, variant: lssg_gssg, tag: dagger5, il: true, rl: true, il_epochs: 30, dagger_rounds: 5, rl_updates: 75, rl_algorithm: ppo, rl_step_cost: 0.015}
  - {name: baseline, run: policy, variant: baseline, il: true, rl: true, il_epochs: 30, rl_updates: 200}
  - {name: baseline_dagger, run: policy, variant: baseline, il: true, rl: false, il_epochs: 30, dagger_rounds: 5}
  - {name: gssg, run: policy, variant: gssg, il: true, rl: true, il_epochs: 30, rl_updates: 200}
  - {name: lssg, run: policy, variant: lssg, il: true, rl: true, il_epochs: 30, rl_updates: 200}
  # the SGGen detector and its cached nodes (docs/sggen.md)
  - {name: detector_dataset, run: detector_dataset, splits: [train, val], frames_train: 80, frames_val: 30, size: 300}
  # v2: the merge model and class models on 80 frames per training floorplan
  - {name: detector, run: detector, frame_stride: 2, segment_stride: 1, epochs_merge: 15, epochs_class: 8, class_models: 3, hidden: 256, merge_threshold: 0.5}
  # v3 (shipped): v2's merge model; class models on 240 frames per training floorplan and of 60 training houses
  - {name: detector_dataset_v3, run: detector_dataset, dataset: detector3, splits: [train, val], train_houses: [detector_houses], frames_train: 240, frames_val: 30, size: 300}
  - {name: detector_v3, run: detector, dataset: detector3, merge_from: detector, merge_threshold: 0.5, detect_merge_threshold: 0.8, segment_stride: 1, epochs_class: 3, class_models: 3, hidden: 256}
  - {name: detector_nodes, run: detector_nodes, splits: [val, test], predictors: [gcn, geometric]}
  - {name: verifier, run: verifier, splits: [val], policies: ['frontier:0', ours_v1], min_steps: 35, starts: 2, every: 5, l2: 1.0, traverse_weight: 0.2}

tables:
  # rows: README row label -> policy (essg evaluate --policies); columns: ours -> the README column's index.
  # The tables of ours (v2) use the default acting rules (no forced minimum, the frontier hand-over after 3
  # steps without progress, to the nearest frontier with 8 frontier cells within 1 m, for at most 60 steps);
  # Frontier-based drives to such frontiers too, 'frontier:0' to the nearest (Yamauchi's, the paper's [33]); the
  # rows measured for ours v1 and the policies trained with it use its rules (min_steps: 35, no stop before step
  # 35); handover: 0 marks the
  # tables measured before the hand-over, the *_nearest tables the rows of its first version (5 steps, the
  # nearest frontier, 30 steps of driving at most).
  - name: table1_relcls
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: relcls}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7}
    rows:
      Random: random
      Frontier-based: frontier
      'Frontier-based, nearest frontier (the paper''s [33])': 'frontier:0'
      ours (LSSG+GSSG+map, IL + DAgger + PPO): ours
      expert (privileged): expert
      Traverse (oracle): traverse
  - name: table1_relcls_nearest
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: relcls, handover: 5, handover_gain: 0, handover_drive: 30, traverse: false}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7}
    rows:
      ours, with the first hand-over (5 steps, the nearest frontier): ours
  - name: table1_relcls_no_handover
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: relcls, handover: 0, traverse: false}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7}
    rows:
      ours, without the frontier hand-over: ours
      LSTM+Act+Pose, IL + 5 DAgger rounds + PPO (ours v2's recipe): lstm_act_pose:dagger_ppo_c0.015
  - name: table1_relcls_v1
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: relcls, min_steps: 35, traverse: false, handover: 0}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7}
    rows:
      LSTM+Act+Pose: lstm_act_pose
      'ours v1 (LSSG+GSSG, IL + DAgger + RL), no stop before step 35': ours_v1
      'ours, no stop before step 35': ours
      LSTM+Act+Pose, IL + 5 DAgger rounds (no RL): lstm_act_pose:dagger
  - name: table1_relcls_plain
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: relcls, min_steps: 0, repeat_blocked: true, traverse: false, handover: 0}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7}
    rows:
      LSTM+Act+Pose, plain argmax: lstm_act_pose
      ours, plain argmax: ours
      ours v1, plain argmax: ours_v1
  - name: table1_sggen
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: sggen}
    columns: {P_node: 8, R_node: 9, F1_node: 10, F1_edge: 11}
    rows:
      Random: random
      Frontier-based: frontier
      'Frontier-based, nearest frontier (the paper''s [33])': 'frontier:0'
      fixed path (40 steps): fixed
      ours (LSSG+GSSG+map, IL + DAgger + PPO): ours
      Traverse (oracle): traverse
  - name: table1_sggen_nearest
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: sggen, handover: 5, handover_gain: 0, handover_drive: 30, traverse: false}
    columns: {P_node: 8, R_node: 9, F1_node: 10, F1_edge: 11}
    rows:
      ours, with the first hand-over (5 steps, the nearest frontier): ours
  - name: table1_sggen_no_handover
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: sggen, handover: 0, traverse: false}
    columns: {P_node: 8, R_node: 9, F1_node: 10, F1_edge: 11}
    rows:
      ours, without the frontier hand-over: ours
      LSTM+Act+Pose, IL + 5 DAgger rounds + PPO (ours v2's recipe): lstm_act_pose:dagger_ppo_c0.015
  - name: table1_sggen_v1
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: sggen, min_steps: 35, traverse: false, handover: 0}
    columns: {P_node: 8, R_node: 9, F1_node: 10, F1_edge: 11}
    rows:
      'ours v1 (LSSG+GSSG, IL + DAgger + RL), no stop before step 35': ours_v1
      LSTM+Act+Pose: lstm_act_pose
      LSTM+Act+Pose, IL + 5 DAgger rounds (no RL): lstm_act_pose:dagger
  - name: table1_sggen_plain
    readme: Table 1
    evaluate: {split: test, starts: 3, detector: sggen, min_steps: 0, repeat_blocked: true, traverse: false, handover: 0}
    columns: {P_node: 8, R_node: 9, F1_node: 10, F1_edge: 11}
    rows:
      ours v1, plain argmax: ours_v1
      LSTM+Act+Pose, plain argmax: lstm_act_pose
  - name: table2
    readme: Table 2
    evaluate: {split: test, starts: 3, detector: relcls, min_steps: 35, traverse: false, handover: 0}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7}
    rows:
      baseline (RGB + action): baseline
      + GSSG: gssg
      + LSSG: lssg
      + LSSG + GSSG: lssg_gssg
      baseline (RGB + action), IL + 5 DAgger rounds: baseline:dagger
      + LSSG + GSSG, IL + 5 DAgger rounds: lssg_gssg:dagger5
      + LSSG + GSSG + map, IL + 5 DAgger rounds (ours v2 before PPO): lssg_gssg_map:dagger
      + LSSG + GSSG + map, factorised head, IL + 5 DAgger rounds: lssg_gssg_map_fact:dagger
  - name: table3
    readme: Table 3
    evaluate: {split: test, starts: 3, detector: relcls, min_steps: 35, traverse: false, handover: 0}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7}
    rows:
      IL (behaviour cloning): lssg_gssg:il
      RL (200 updates from scratch): lssg_gssg:rl
      IL + RL (200 updates): lssg_gssg:il_rl
      IL + DAgger (3 rounds): lssg_gssg:dagger3
      IL + DAgger (3 rounds) + RL (150 updates): lssg_gssg:dagger3_rl
      IL + DAgger (5 rounds): lssg_gssg:dagger5
      'IL + DAgger (5 rounds) + RL (best of 150 updates: 50)': lssg_gssg:dagger5_rl
      IL + DAgger (8 rounds): lssg_gssg:dagger
      'IL + DAgger (8 rounds) + RL (best of 150 updates: 150; ours v1)': ours_v1
  - name: table2_sggen
    readme: Table 2 (SGGen)
    evaluate: {split: test, starts: 3, detector: sggen, min_steps: 35, traverse: false, handover: 0}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, F1_edge: 5}
    rows:
      baseline (RGB + action): baseline
      + GSSG: gssg
      + LSSG: lssg
      + LSSG + GSSG: lssg_gssg
      baseline (RGB + action), IL + 5 DAgger rounds: baseline:dagger
      + LSSG + GSSG, IL + 5 DAgger rounds: lssg_gssg:dagger5
      + LSSG + GSSG + map, IL + 5 DAgger rounds (ours v2 before PPO): lssg_gssg_map:dagger
      + LSSG + GSSG + map, factorised head, IL + 5 DAgger rounds: lssg_gssg_map_fact:dagger
  - name: table2_sggen_relcls
    readme: Table 2 (SGGen)
    evaluate: {split: test, starts: 3, detector: relcls, min_steps: 35, traverse: false, handover: 0}
    columns: {F1_node: 6, F1_edge: 7}
    rows:
      baseline (RGB + action): baseline
      + GSSG: gssg
      + LSSG: lssg
      + LSSG + GSSG: lssg_gssg
      baseline (RGB + action), IL + 5 DAgger rounds: baseline:dagger
      + LSSG + GSSG, IL + 5 DAgger rounds: lssg_gssg:dagger5
      + LSSG + GSSG + map, IL + 5 DAgger rounds (ours v2 before PPO): lssg_gssg_map:dagger
      + LSSG + GSSG + map, factorised head, IL + 5 DAgger rounds: lssg_gssg_map_fact:dagger
  - name: table3_sggen
    readme: Table 3 (SGGen)
    evaluate: {split: test, starts: 3, detector: sggen, min_steps: 35, traverse: false, handover: 0}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, F1_edge: 5}
    rows:
      IL (behaviour cloning): lssg_gssg:il
      RL (200 updates from scratch): lssg_gssg:rl
      IL + RL (200 updates): lssg_gssg:il_rl
      IL + DAgger (3 rounds): lssg_gssg:dagger3
      IL + DAgger (3 rounds) + RL (150 updates): lssg_gssg:dagger3_rl
      IL + DAgger (5 rounds): lssg_gssg:dagger5
      'IL + DAgger (5 rounds) + RL (best of 150 updates: 150)': lssg_gssg:dagger5_rl
      IL + DAgger (8 rounds): lssg_gssg:dagger
      'IL + DAgger (8 rounds) + RL (best of 150 updates: 150; ours v1)': ours_v1
  - name: table3_sggen_relcls
    readme: Table 3 (SGGen)
    evaluate: {split: test, starts: 3, detector: relcls, min_steps: 35, traverse: false, handover: 0}
    columns: {F1_node: 6, F1_edge: 7}
    rows:
      IL (behaviour cloning): lssg_gssg:il
      RL (200 updates from scratch): lssg_gssg:rl
      IL + RL (200 updates): lssg_gssg:il_rl
      IL + DAgger (3 rounds): lssg_gssg:dagger3
      IL + DAgger (3 rounds) + RL (150 updates): lssg_gssg:dagger3_rl
      IL + DAgger (5 rounds): lssg_gssg:dagger5
      'IL + DAgger (5 rounds) + RL (best of 150 updates: 150)': lssg_gssg:dagger5_rl
      IL + DAgger (8 rounds): lssg_gssg:dagger
      'IL + DAgger (8 rounds) + RL (best of 150 updates: 150; ours v1)': ours_v1
  - name: captions
    readme: Captions
    evaluate: {split: test, starts: 3, detector: relcls, captions: true, traverse: false}
    columns: {BLEU: 1, object_recall: 2, relation_recall: 3}
    rows:
      Random: random
      Frontier-based: frontier
      'Frontier-based, nearest frontier (the paper''s [33])': 'frontier:0'
      ours: ours
  - name: captions_v1
    readme: Captions
    evaluate: {split: test, starts: 3, detector: relcls, captions: true, min_steps: 35, traverse: false, handover: 0}
    columns: {BLEU: 1, object_recall: 2, relation_recall: 3}
    rows:
      LSTM+Act+Pose (no stop before step 35): lstm_act_pose
      ours v1 (no stop before step 35): ours_v1
  - name: budgets
    readme: Budget curves
    evaluate: {split: test, starts: 3, detector: relcls, budgets: [10, 20, 30, 40]}
    columns: {F1_node: 1, F1_edge: 2, F1_node@10: 3, F1_edge@10: 4, F1_node@20: 5, F1_edge@20: 6, F1_node@30: 7, F1_edge@30: 8}
    rows:
      Random: random
      Frontier-based: frontier
      'Frontier-based, nearest frontier (the paper''s [33])': 'frontier:0'
      ours: ours
      expert (privileged): expert
      Traverse (oracle): traverse
  - name: baselines_v2
    readme: Every learned baseline trained with ours v2's recipe
    evaluate: {split: test, starts: 10, detector: relcls, budgets: [10, 20], traverse: false, handover: 0}
    columns: {NoS: 2, F1_node: 3, F1_edge: 4, F1_edge@20: 5}
    rows:
      baseline (RGB + action): baseline:dagger_ppo_c0.015
      + GSSG: gssg:dagger_ppo_c0.015
      + LSSG: lssg:dagger_ppo_c0.015
      + LSSG + GSSG (ours without the map): lssg_gssg:dagger5_ppo_c0.015
      LSTM+Act+Pose: lstm_act_pose:dagger_ppo_c0.015
      PPO+Map (PPO alone, 300 updates): baseline_map:ppo
      ours (+ LSSG + GSSG + map): ours
  - name: baselines_v2_rules
    readme: The learned baselines with today's default rules
    evaluate: {split: test, starts: 10, detector: relcls, budgets: [10, 20], traverse: false}
    columns: {NoS: 1, F1_node: 2, F1_edge: 3, F1_edge@20: 4}
    rows:
      baseline (RGB + action): baseline:dagger_ppo_c0.015
      + GSSG: gssg:dagger_ppo_c0.015
      + LSSG: lssg:dagger_ppo_c0.015
      + LSSG + GSSG (ours without the map): lssg_gssg:dagger5_ppo_c0.015
      LSTM+Act+Pose: lstm_act_pose:dagger_ppo_c0.015
      PPO+Map (PPO alone, 300 updates): baseline_map:ppo
      ours (+ LSSG + GSSG + map): ours
  - name: table_houses
    readme: Houses
    evaluate: {split: test_houses, starts: 3, detector: relcls, max_steps: 200, budgets: [50, 100, 200]}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7, F1_node@50: 8, F1_edge@50: 9, F1_node@100: 10, F1_edge@100: 11}
    rows:
      Random: random
      Frontier-based: frontier
      'Frontier-based, nearest frontier (the paper''s [33])': 'frontier:0'
      ours (trained on iTHOR rooms): ours
      ours v1 (trained on iTHOR rooms): ours_v1
      ours_houses (+ 10 train houses): stage:ours_houses
      expert (privileged): expert
      Traverse (oracle): traverse
  - name: table_houses_nearest
    readme: Houses
    evaluate: {split: test_houses, starts: 3, detector: relcls, max_steps: 200, budgets: [50, 100, 200], handover: 5, handover_gain: 0, handover_drive: 30, traverse: false}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7, F1_node@50: 8, F1_edge@50: 9, F1_node@100: 10, F1_edge@100: 11}
    rows:
      ours, with the first hand-over (5 steps, the nearest frontier): ours
      ours_houses, with the first hand-over (5 steps, the nearest frontier): stage:ours_houses
  - name: table_houses_no_handover
    readme: Houses
    evaluate: {split: test_houses, starts: 3, detector: relcls, max_steps: 200, budgets: [50, 100, 200], handover: 0, traverse: false}
    columns: {NoS: 1, P_node: 2, R_node: 3, F1_node: 4, P_edge: 5, R_edge: 6, F1_edge: 7, F1_node@50: 8, F1_edge@50: 9, F1_node@100: 10, F1_edge@100: 11}
    rows:
      ours, without the frontier hand-over: ours
      ours_houses, without the frontier hand-over: stage:ours_houses
      LSTM+Act+Pose, IL + 5 DAgger rounds + PPO: lstm_act_pose:dagger_ppo_c0.015
      PPO+Map (300 updates): baseline_map:ppo

# --quick: the whole chain on a few small scenes with tiny budgets (a test of the suite runs it)
quick:
  scenes: {train: [FloorPlan25, FloorPlan26], val: [FloorPlan25], test: [FloorPlan26], train_houses: [],
           val_houses: [], test_houses: [House_test_7], detector_houses: []}
  stages:
    cache: {size: 64}
    encoder: {epochs: 1, stride: 8}
    gcn: {epochs: 1, stride: 4}
    demos: {per_scene: 2}
    policy: {il_epochs: 1, rl_updates: 1, dagger_rounds: 1}
    detector_dataset: {frames_train: 3, frames_val: 2, size: 64}
    detector: {epochs_merge: 1, epochs_class: 1, class_models: 1, hidden: 16}
    verifier: {starts: 1}
  tables: {starts: 1, max_steps: 20}   # caps of the tables that have them
