"""Pure parts of the policy: the expert (5.2.1), vectorisation, the Fig. 4 model, returns, the frontier explorer."""
import math

import numpy as np
import pytest
import torch

from essg_graph.scene_graph import Box3D, ObjectNode, Relation, SceneGraph
from essg_policy.egomap import CHANNELS, MAP_SHAPE, SIZE, EgoMap
from essg_policy.expert import STOP_ACTION, bfs, expert_action, expert_demonstration, interpolate, next_waypoint
from essg_policy.frontier import FREE, OCCUPIED, UNKNOWN, FrontierExplorer, FrontierParams, OccupancyGrid
from essg_policy.models import PolicyConfig, PolicyNet
from essg_policy.observation import PolicyObservation
from essg_policy.policies import PLAIN, STOP, ActingRules
from essg_policy.training import RLConfig, Sequence_, discounted_returns, gae, reinforce
from essg_policy.vectorize import GSSG_DIM, LSSG_DIM, gssg_vector, lssg_vector, pose_vector
from essg_sim_bridge.actions import (
    FORWARD,
    MAX_STEPS,
    NO_ROTATION,
    NUM_ACTIONS,
    RUNNING,
    STOPPED,
    ActionError,
    EpisodeRules,
    action_index,
)


def corridor(n=6):
    """Viewpoints 0..n-1 on a line: action 3 goes right, 4 goes left, everything else stays (or stops)."""
    t = np.tile(np.arange(n)[:, None], (1, 27))
    t[:, 3] = np.minimum(np.arange(n) + 1, n - 1)
    t[:, 4] = np.maximum(np.arange(n) - 1, 0)
    return t


def test_waypoint_is_the_closest_viewpoint_with_unseen_objects():
    visible = [frozenset(), frozenset(), frozenset({'a'}), frozenset(), frozenset({'b', 'c', 'd'}), frozenset()]
    assert next_waypoint(corridor(), visible, 0, set()) == (2, 2)        # closest wins over the richer one
    assert next_waypoint(corridor(), visible, 0, {'a'}) == (4, 4)
    assert next_waypoint(corridor(), visible, 0, {'a', 'b', 'c', 'd'}) is None
    assert bfs(corridor(), 5, reverse=True).tolist() == [5, 4, 3, 2, 1, 0]


def queue_bfs(transitions, source, reverse=False):
    """The textbook breadth-first search, for reference."""
    from collections import deque
    n = len(transitions)
    edges = [[] for _ in range(n)]
    for v in range(n):
        for w in transitions[v].tolist():
            if w != v:
                (edges[w].append(v) if reverse else edges[v].append(w))
    dist, queue = [-1] * n, deque([source])
    dist[source] = 0
    while queue:
        v = queue.popleft()
        for w in edges[v]:
            if dist[w] < 0:
                dist[w] = dist[v] + 1
                queue.append(w)
    return dist


def test_bfs_gives_the_distances_of_a_queue_search_both_ways():
    rng = np.random.default_rng(0)
    for n in (1, 7, 60, 300):
        t = rng.integers(0, n, size=(n, 27))
        stay = rng.random((n, 27)) < 0.7          # most moves are blocked; some viewpoints reach nothing
        t[stay] = np.repeat(np.arange(n)[:, None], 27, axis=1)[stay]
        t[: n // 5] = np.arange(n // 5)[:, None]
        for source in rng.integers(0, n, 4).tolist():
            for reverse in (False, True):
                assert bfs(t, source, reverse).tolist() == queue_bfs(t, source, reverse)


def test_beam_search_prefers_the_path_that_sees_more():
    # two 2-step routes 0 -> 3: via 1 (sees x) or via 2 (sees nothing)
    t = np.tile(np.arange(4)[:, None], (1, 27))
    t[0, 5], t[0, 6], t[1, 7], t[2, 7] = 2, 1, 3, 3
    visible = [frozenset(), frozenset({'x'}), frozenset(), frozenset({'y'})]
    assert interpolate(t, visible, 0, 3, 2, set()) == [6, 7]


def test_expert_visits_everything_then_stops_within_budget():
    visible = [frozenset(), frozenset(), frozenset({'a'}), frozenset(), frozenset({'b'}), frozenset({'c'})]
    demo = expert_demonstration('test', corridor(), visible, 0, max_steps=40)
    assert demo.actions == [3, 3, 3, 3, 3, STOP_ACTION] and demo.seen == 3 and demo.waypoints == [2, 4, 5]
    short = expert_demonstration('test', corridor(), visible, 0, max_steps=3)
    assert len(short.actions) == 3


def test_expert_action_from_any_state_is_dagger_s_label():
    """From the demonstration's own states the per-state expert repeats the demonstration; from a
    state the demonstration never visits it still heads for the nearest unseen object."""
    visible = [frozenset(), frozenset(), frozenset({'a'}), frozenset(), frozenset({'b'}), frozenset({'c'})]
    demo = expert_demonstration('test', corridor(), visible, 0, max_steps=40)
    seen: set = set()
    for v, action in zip(demo.viewpoints, demo.actions):
        seen |= visible[v]
        assert expert_action(corridor(), visible, v, seen) == action
    assert expert_action(corridor(), visible, 5, {'c'}) == 4               # back left, towards b and a
    assert expert_action(corridor(), visible, 3, {'a', 'b', 'c'}) == STOP_ACTION


def graph_with(nodes, edges=()):
    g = SceneGraph()
    for i, (label, center) in enumerate(nodes, 1):
        g.add_node(ObjectNode(i, label, Box3D(center, (0.2, 0.2, 0.2)), viewpoints={(0, 0, i)}))
    for s, o, p in edges:
        g.add_edge(Relation(s, o, p))
    return g


def test_vectors_count_classes_predicates_and_where_objects_are():
    g = graph_with([('Chair', (1.0, 0.0, 0.5)), ('Chair', (0.0, 2.0, 0.5)), ('Apple', (-3.0, 0.0, 1.0))],
                   [(1, 2, 'next_to')])
    l_vec = lssg_vector(g, (0.0, 0.0, 1.5), 0.0)
    g_vec = gssg_vector(g, (0.0, 0.0, 1.5), 0.0, step=20)
    assert l_vec.shape == (LSSG_DIM,) and g_vec.shape == (GSSG_DIM,)
    from essg_graph.labels import CLASS_INDEX, PREDICATE_INDEX
    assert l_vec[CLASS_INDEX['Chair']] == pytest.approx(math.log1p(2))
    assert l_vec[117 + PREDICATE_INDEX['next_to']] == pytest.approx(math.log1p(1))
    sectors = l_vec[133:141]
    assert sectors[0] > 0 and sectors[2] > 0 and sectors[4] > 0   # ahead, left (+y), behind
    turned = lssg_vector(g, (0.0, 0.0, 1.5), math.pi / 2)[133:141]
    assert turned[0] > 0 and turned[6] > 0                         # the +y chair is now ahead, +x on the right
    assert g_vec[-1] == pytest.approx(0.5)                         # step / 40
    assert np.allclose(pose_vector((1.0, 0.0, 0), 0.0, (0.0, 0.0, 0), math.pi / 2), [0.0, -0.2, 0.0, -1.0], atol=1e-6)


@pytest.mark.parametrize('variant', ['lssg_gssg', 'lssg', 'gssg', 'baseline', 'lstm_act_pose', 'lssg_gssg_map'])
def test_model_variants_step_by_step_equals_whole_sequence(variant):
    torch.manual_seed(0)
    model = PolicyNet(PolicyConfig.for_variant(variant)).eval()
    T = 5
    inputs = {'feature': torch.randn(1, T, 128), 'lssg': torch.randn(1, T, LSSG_DIM),
              'gssg': torch.randn(1, T, GSSG_DIM), 'pose': torch.randn(1, T, 4),
              'prev_action': torch.randint(0, NUM_ACTIONS + 1, (1, T)),
              'map': torch.randint(0, 256, (1, T) + MAP_SHAPE, dtype=torch.uint8)}
    with torch.no_grad():
        whole, _ = model(inputs)
        state, steps = None, []
        for t in range(T):
            out, state = model({k: v[:, t:t + 1] for k, v in inputs.items()}, state)
            steps.append(out)
    assert whole.shape == (1, T, NUM_ACTIONS)
    assert torch.allclose(whole, torch.cat(steps, 1), atol=1e-5)
    assert model.config.variant == variant


def test_discounted_returns_follow_eq_5():
    assert np.allclose(discounted_returns([1.0, 0.0, 2.0], 0.5), [1.5, 1.0, 2.0])


def test_gae_spans_one_step_td_errors_to_discounted_returns():
    rewards, values = [1.0, 0.0, 2.0], np.array([0.5, 1.0, 0.25])
    assert np.allclose(gae(rewards, np.zeros(3), 0.5, 1.0), discounted_returns(rewards, 0.5))   # no critic
    deltas = [1.0 + 0.5 * 1.0 - 0.5, 0.0 + 0.5 * 0.25 - 1.0, 2.0 - 0.25]                      # episode ends: V = 0
    assert np.allclose(gae(rewards, values, 0.5, 0.0), deltas)


def _bandit_sampler(rewarded: int, steps: int = 6, episodes: int = 8):
    """Episodes of random inputs in which only ``rewarded`` earns a reward, actions drawn from the model."""
    def sample(model, update, pick):
        rng = np.random.default_rng(update)
        out = []
        for _ in range(episodes):
            inputs = {'feature': rng.normal(size=(steps, 128)).astype(np.float32),
                      'lssg': rng.random((steps, LSSG_DIM)).astype(np.float32),
                      'gssg': rng.random((steps, GSSG_DIM)).astype(np.float32),
                      'pose': np.zeros((steps, 4), np.float32), 'prev_action': np.full(steps, 5, np.int64)}
            with torch.no_grad():
                logits, _ = model({k: torch.as_tensor(v)[None] for k, v in inputs.items()})
            actions = torch.distributions.Categorical(logits=logits[0]).sample().numpy()
            out.append((Sequence_(inputs, actions.astype(np.int64)), [float(a == rewarded) for a in actions]))
        return out
    return sample


@pytest.mark.parametrize(('algorithm', 'factorised'), [('ppo', False), ('reinforce', False), ('ppo', True)])
def test_reinforcement_makes_the_rewarded_action_likelier(algorithm, factorised, tmp_path):
    torch.manual_seed(0)
    model = PolicyNet(PolicyConfig(hidden=32, graph_hidden=16, rgb_hidden=16, factorised=factorised))
    sample = _bandit_sampler(rewarded=7)

    def p_rewarded() -> float:
        seq, _ = sample(model, 999, None)[0]
        with torch.no_grad():
            logits, _ = model({k: torch.as_tensor(v)[None] for k, v in seq.inputs.items()})
        return float(torch.softmax(logits, -1)[0, :, 7].mean())

    before = p_rewarded()
    rc = RLConfig(updates=15, algorithm=algorithm, ppo_lr=3e-3, lr=0.05, entropy=0.0)
    reinforce(model, sample, tmp_path, rc)
    assert p_rewarded() > 2 * before
    assert (tmp_path / 'rl_last.pt').is_file() and (tmp_path / 'last.pt').is_file()


def _marked(sampler, acted: bool):
    """``sampler``'s episodes with every step marked as chosen by the network (``acted``) or by the hand-over."""
    def sample(model, update, pick):
        return [(Sequence_(seq.inputs, seq.actions, np.full(len(seq.actions), acted)), rewards)
                for seq, rewards in sampler(model, update, pick)]
    return sample


@pytest.mark.parametrize('algorithm', ['ppo', 'reinforce'])
def test_the_fine_tune_learns_only_from_the_steps_the_network_chose(algorithm, tmp_path):
    """Steps the frontier hand-over drove (Sequence_.acted False) are in the returns, not in the policy's gradient:
    episodes of such steps alone leave the policy as it was; the same episodes chosen by the network move it."""
    def params(model) -> list[torch.Tensor]:
        return [q.detach().clone() for q in model.parameters()]

    rc = RLConfig(updates=3, algorithm=algorithm, ppo_lr=3e-3, lr=0.05)
    for acted, moves in ((False, False), (True, True)):
        torch.manual_seed(0)
        model = PolicyNet(PolicyConfig(hidden=32, graph_hidden=16, rgb_hidden=16))
        before = params(model)
        reinforce(model, _marked(_bandit_sampler(rewarded=7), acted), tmp_path / f'{algorithm}_{acted}', rc)
        changed = any(not torch.equal(a, b) for a, b in zip(before, params(model)))
        assert changed == moves


def test_the_step_cost_scaled_to_the_budget_charges_a_long_episode_less_per_action(tmp_path):
    model = PolicyNet(PolicyConfig(hidden=32, graph_hidden=16, rgb_hidden=16))
    bandit = _bandit_sampler(rewarded=-1, steps=5, episodes=2)     # no reward: the return is the cost alone

    def returns(budget: int | None, step_cost_budget: int) -> float:
        def sample(m, update, pick):
            return [(seq, rewards) if budget is None else (seq, rewards, budget)
                    for seq, rewards in bandit(m, update, pick)]
        out = tmp_path / f'{budget}_{step_cost_budget}'
        reinforce(model, sample, out, RLConfig(updates=1, step_cost=0.01, step_cost_budget=step_cost_budget,
                                               lr=0.0))
        return float((out / 'rl_curves.csv').read_text().splitlines()[1].split(',')[1])

    assert returns(40, 40) == pytest.approx(-0.05)                  # a room: 5 actions at the full cost
    assert returns(200, 40) == pytest.approx(-0.01)                 # a house's budget: a fifth per action
    assert returns(200, 0) == returns(None, 40) == pytest.approx(-0.05)   # unscaled, or no budget given


def test_the_step_cost_on_the_networks_own_steps_leaves_the_hand_overs_steps_at_rho(tmp_path):
    model = PolicyNet(PolicyConfig(hidden=32, graph_hidden=16, rgb_hidden=16))
    bandit = _bandit_sampler(rewarded=-1, steps=5, episodes=2)     # no reward: the return is the cost alone
    own = np.array([True, True, False, False, True])                 # steps 3 and 4 driven by the hand-over

    def returns(own_steps: bool, acted) -> float:
        def sample(m, update, pick):
            return [(Sequence_(seq.inputs, seq.actions, acted), rewards) for seq, rewards in bandit(m, update, pick)]
        out = tmp_path / f'{own_steps}_{acted is None}'
        reinforce(model, sample, out, RLConfig(updates=1, step_cost=0.01, step_cost_own_steps=own_steps, lr=0.0))
        return float((out / 'rl_curves.csv').read_text().splitlines()[1].split(',')[1])

    assert returns(True, own) == pytest.approx(-0.03)               # the network's 3 actions pay
    assert returns(False, own) == returns(True, None) == pytest.approx(-0.05)   # every action, or no marks


def _egomap_of(yaw: float, forward: float, left: float) -> np.ndarray:
    """The map after one step at (1, 2) facing ``yaw``: a wall 2 m away, one node ahead / to the left."""
    fx, fy = math.cos(yaw), math.sin(yaw)
    graph = SceneGraph()
    centre = (1.0 + forward * fx - left * fy, 2.0 + forward * fy + left * fx, 0.5)
    graph.nodes[1] = ObjectNode(1, 'Chair', Box3D(centre, (0.4, 0.4, 0.8)))
    K = np.array([[150.0, 0, 150.0], [0, 150.0, 150.0], [0, 0, 1]])
    return EgoMap().update((1.0, 2.0, 1.5), yaw, np.full(60, 2.0, np.float32), K, 300, graph)


def test_the_egocentric_map_turns_with_the_agent():
    maps = [_egomap_of(h * math.pi / 2, 1.2, 0.7) for h in range(4)]
    assert maps[0].shape == MAP_SHAPE and maps[0].dtype == np.uint8
    for m in maps[1:]:
        assert np.array_equal(m, maps[0])             # the same view in any heading: the map is egocentric
    occupied, free, objects = maps[0][CHANNELS.index('occupied')], maps[0][CHANNELS.index('free')], \
        maps[0][CHANNELS.index('objects')]
    centre = SIZE // 2
    rows = np.nonzero(occupied)[0]
    assert rows.min() >= centre + 2 and rows.max() <= centre + 3     # the wall 2 m ahead (0.5 m cells): rows ahead
    assert free[centre + 1, centre] > 0 and free[centre - 2].sum() == 0   # free ahead, nothing known behind
    assert np.argwhere(objects).tolist() == [[centre + 2, centre + 1]]   # 1.2 m ahead, 0.7 m to the left
    far = maps[0][len(CHANNELS) + CHANNELS.index('objects')]
    assert np.argwhere(far).tolist() == [[centre, centre]]            # 1.5 m cells: the agent's own cell


def test_frontier_marks_free_and_occupied_and_stops_when_known():
    explorer = FrontierExplorer()
    K = np.array([[150.0, 0, 149.5], [0, 150.0, 149.5], [0, 0, 1]])
    scan = np.full(60, 1.0, np.float32)     # a wall 1 m ahead across the view
    explorer.integrate((0.0, 0.0, 1.5), 0.0, scan, K, 300)
    cell = explorer._cells(np.array([0.5, 0.0]))
    wall = explorer._cells(np.array([0.999, 0.03]))   # just inside the wall's cell (not on a cell border)
    assert explorer.grid[cell[0], cell[1]] == FREE and explorer.grid[wall[0], wall[1]] == OCCUPIED
    action = explorer.act((0.0, 0.0, 1.5), 0.0, scan, K, 300)
    assert action != 1                       # unknown all around: it looks or moves, it does not stop


def test_scan_integration_marks_the_cells_bearing_after_bearing_marking_gives():
    """integrate (all bearings at once) leaves the grid the first version's loop over bearings left: free up to
    each range, obstacles occupied whichever ray crossed them, cells occupied before never freed."""
    import math

    from essg_policy.scan import bin_bearings

    def by_bearing(grid: OccupancyGrid, position, yaw, scan):
        n = grid.grid.shape[0]
        for bearing, rng in zip(grid._bearings, scan):
            direction = np.array([math.cos(yaw + bearing), math.sin(yaw + bearing)])
            reach = min(float(rng), grid.scan_params.max_range)
            steps = np.arange(0.0, reach, grid.p.resolution / 2)
            cells = grid._cells(np.asarray(position[:2], float) + steps[:, None] * direction)
            cells = cells[(cells >= 0).all(axis=1) & (cells < n).all(axis=1)]
            free = grid.grid[cells[:, 0], cells[:, 1]] != OCCUPIED
            grid.grid[cells[free, 0], cells[free, 1]] = FREE
            if math.isfinite(rng) and rng < grid.scan_params.max_range:
                hit = grid._cells(np.asarray(position[:2], float) + rng * direction)
                if (hit >= 0).all() and (hit < n).all():
                    grid.grid[hit[0], hit[1]] = OCCUPIED

    rng = np.random.default_rng(4)
    K = np.array([[150.0, 0, 149.5], [0, 150.0, 149.5], [0, 0, 1]])
    mine, reference = OccupancyGrid(FrontierParams(size=8.0)), OccupancyGrid(FrontierParams(size=8.0))
    reference._bearings = bin_bearings(K, 300, 60)
    for step in range(30):
        position = (*rng.uniform(-3, 3, 2), 1.5)            # near the border too: rays leave the grid
        yaw = float(rng.uniform(-math.pi, math.pi))
        scan = rng.uniform(0.0, 8.0, 60).astype(np.float32)  # beyond max_range (6 m): free to 6 m, no obstacle
        scan[rng.random(60) < 0.2] = np.inf
        scan[:3] = (0.0, 6.0, 0.05)
        mine.integrate(position, yaw, scan, K, 300)
        by_bearing(reference, position, yaw, scan)
        assert np.array_equal(mine.grid, reference.grid), step
    assert (mine.grid == OCCUPIED).sum() > 100 and (mine.grid == FREE).sum() > 1000


def test_frontier_plans_across_unseen_gaps_between_scan_rays():
    """Free space seen with a gap between rays in every agent footprint: the 'all_free' rule (the first
    version) finds no standing cell and stops at once; 'no_obstacle' walks on (seen obstacles still bar)."""
    plans = {}
    for rule in ('all_free', 'no_obstacle'):
        explorer = FrontierExplorer(FrontierParams(traversable=rule))
        ix, iy = explorer._cells(np.array([0.0, 0.0]))
        explorer.grid[ix - 4:ix + 20, iy - 6:iy + 7] = FREE            # a corridor 3 m long ahead (+x)
        explorer.grid[ix - 4:ix + 20:3, iy - 6:iy + 7:3] = UNKNOWN      # cells no ray crossed
        explorer.grid[ix - 4:ix + 20, iy + 7] = OCCUPIED                # its walls
        explorer.grid[ix - 4:ix + 20, iy - 7] = OCCUPIED
        explorer._update_frontier_cells()
        plans[rule] = explorer.plan((0, 0))
        assert all(not (explorer._window(c, 0.2) == OCCUPIED).any() for c in plans[rule] or [])
    assert plans['all_free'] is None and plans['no_obstacle'] is not None
    with pytest.raises(ValueError):
        FrontierParams(traversable='anywhere')


def test_frontier_with_a_gain_skips_a_small_gap_for_the_open_unknown_beyond():
    """A seen room with one unseen cell 0.5 m away and a door 2 m away onto unknown space: the nearest frontier
    is the gap; with min_gain the target is the door (the unknown behind the seen walls is no frontier); with a
    gain no frontier has, the gap again."""
    targets = {}
    for gain in (0, 6, 10_000):
        explorer = FrontierExplorer(FrontierParams(min_gain=gain))
        ix, iy = explorer._cells(np.array([0.0, 0.0]))
        explorer.grid[ix - 12:ix + 17, iy - 12:iy + 13] = OCCUPIED          # the walls
        explorer.grid[ix - 11:ix + 16, iy - 11:iy + 12] = FREE              # the room, seen
        explorer.grid[ix - 4, iy] = UNKNOWN                                 # a gap 0.5 m behind the start
        explorer.grid[ix + 16, iy - 3:iy + 4] = FREE                        # a door in the +x wall, 2 m away
        explorer.grid[ix + 17:, :] = UNKNOWN                                # the unknown room beyond it
        explorer._update_frontier_cells()
        path = explorer.plan((0, 0))
        targets[gain] = path[-1][0] * explorer.p.cell                       # the target's x (m)
    assert targets[0] < 0 and targets[6] > 1.0 and targets[10_000] < 0
    with pytest.raises(ValueError):
        FrontierParams(min_gain=-1)
    EgoMap(occupancy=FrontierExplorer(FrontierParams(min_gain=6)))   # a map shares a grid that plans otherwise
    with pytest.raises(ValueError):
        EgoMap(occupancy=OccupancyGrid(FrontierParams(size=8.0)))     # but not one of another size


def _obs(step: int, last_action: int, blocked: bool) -> PolicyObservation:
    return PolicyObservation(step=step, position=(0.0, 0.0, 1.5), yaw=0.0, feature=None, local_graph=SceneGraph(),
                             global_graph=SceneGraph(), last_action=last_action, blocked=blocked)


def test_acting_rules_hold_back_an_early_stop_and_a_blocked_repeat():
    forward = action_index(FORWARD, NO_ROTATION)
    logits = np.zeros(NUM_ACTIONS, np.float32)
    logits[STOP], logits[forward] = 5.0, 4.0
    rules = ActingRules(min_steps=5, avoid_blocked=True)
    assert int(np.argmax(rules.mask(logits, _obs(3, forward, False)))) == forward   # step 4 of 5: no stop
    assert int(np.argmax(rules.mask(logits, _obs(4, forward, False)))) == STOP      # step 5: stop allowed
    logits[STOP] = 0.0
    assert int(np.argmax(rules.mask(logits, _obs(9, forward, True)))) != forward     # forward was blocked
    assert int(np.argmax(rules.mask(logits, _obs(9, forward, False)))) == forward
    assert logits[forward] == 4.0                                                   # masks work on a copy
    assert np.array_equal(PLAIN.mask(logits, _obs(0, forward, True)), logits)
    assert PLAIN.describe() == 'plain argmax'


def test_episode_rules_end_on_stop_or_when_the_budget_is_spent():
    rules = EpisodeRules(max_steps=3)
    forward = action_index(FORWARD, NO_ROTATION)
    assert rules.outcome(forward, 1) == RUNNING and rules.outcome(forward, 2) == RUNNING
    assert rules.outcome(forward, 3) == MAX_STEPS                 # the third move spends the budget
    assert rules.outcome(STOP, 0) == STOPPED
    assert not rules.budget_spent(2) and rules.budget_spent(3)    # at step 3 only the stop is left
    with pytest.raises(ActionError):
        EpisodeRules(max_steps=0)


def _handover_obs(step: int, nodes: int, scan=None) -> PolicyObservation:
    graph = SceneGraph()
    for i in range(1, nodes + 1):
        graph.add_node(ObjectNode(i, 'Chair', Box3D((float(i), 0.0, 0.5), (0.4, 0.4, 0.8))))
    K = np.array([[150.0, 0, 149.5], [0, 150.0, 149.5], [0, 0, 1]])
    return PolicyObservation(step=step, position=(0.0, 0.0, 1.5), yaw=0.0, feature=None, local_graph=SceneGraph(),
                             global_graph=graph, scan=np.full(60, 2.0, np.float32) if scan is None else scan, K=K)


def test_frontier_hand_over_drives_after_the_patience_and_hands_back_on_a_new_node():
    from essg_policy.handover import FrontierHandover, HandoverError, HandoverParams
    back = action_index(5, 0)                # the learned policy only steps back (where it stands: the pose is fixed)
    handover = FrontierHandover(HandoverParams(patience=3, max_drive=5))
    assert [handover.act(_handover_obs(t, nodes=2), back) for t in range(3)] == [back] * 3
    assert handover.handovers == 0           # step 0 found nodes and cells; steps 1, 2: no progress
    driven = handover.act(_handover_obs(3, nodes=2), back)
    assert handover.handovers == 1 and driven not in (back, STOP)   # the third quiet step: the explorer's action
    assert handover.act(_handover_obs(4, nodes=2), STOP) == STOP    # the policy's stop is always taken
    assert handover.act(_handover_obs(5, nodes=3), back) == back    # a new node: back to the policy
    assert handover.driving == 0 and handover.quiet == 0
    taken = [handover.act(_handover_obs(t, nodes=3), back) for t in range(6, 14)]
    assert taken[:2] == [back] * 2 and back not in taken[2:7] and taken[7] == back   # max_drive 5, then back
    assert handover.handovers == 2 and handover.driven == 6
    with pytest.raises(HandoverError):
        handover.act(PolicyObservation(step=0, position=(0.0, 0.0, 1.5), yaw=0.0, feature=None,
                                       local_graph=SceneGraph(), global_graph=SceneGraph()), back)
    with pytest.raises(HandoverError):
        HandoverParams(patience=0)
    handover.reset()
    assert handover.act(_handover_obs(0, nodes=0), back) == back and handover.handovers == 0


def test_hold_stop_keeps_exploring_while_a_large_frontier_is_left():
    """With hold_stop the policy's stop waits while the explorer can reach that large a frontier (here: all of the
    unknown beyond a 2 m scan); without it, or once no frontier that large is left, the stop is taken."""
    from essg_policy.handover import FrontierHandover, HandoverParams
    held = FrontierHandover(HandoverParams(patience=3, hold_stop=8))
    action = held.act(_handover_obs(0, nodes=1), STOP)
    assert action != STOP and held.held == 1 and held.driving == 1
    assert FrontierHandover(HandoverParams(patience=3)).act(_handover_obs(0, nodes=1), STOP) == STOP
    huge = FrontierHandover(HandoverParams(patience=3, hold_stop=10_000))   # no frontier has that many cells
    assert huge.act(_handover_obs(0, nodes=1), STOP) == STOP and huge.held == 0
    with pytest.raises(ValueError):
        ActingRules(hold_stop=8)                                            # it needs the hand-over


def test_frontier_hand_over_is_an_acting_rule_of_every_learned_policy():
    rules = ActingRules(avoid_blocked=True, handover=10)
    assert rules.describe() == 'no blocked move repeated, frontier hand-over after 10 steps without progress'
    assert ActingRules(handover=10, handover_gain=48).handover_for_episode().explorer.p.min_gain == 48
    assert ActingRules(handover=10, handover_drive=60).handover_for_episode().params.max_drive == 60
    with pytest.raises(ValueError):
        ActingRules(handover=10, handover_drive=0)
    assert rules.handover_for_episode() is not rules.handover_for_episode()   # one per episode
    assert PLAIN.handover_for_episode() is None
    with pytest.raises(ValueError):
        ActingRules(handover=-1)


@pytest.mark.parametrize('variant', ['lssg_gssg_map', 'lssg_gssg'])
def test_a_learned_policy_hands_over_on_the_grid_its_map_draws(variant, tmp_path):
    """With the map, the hand-over plans on the map's own grid (one scan integration per step); without, on its
    own. Either way a policy stuck in place (the same frame, no new node) is driven after the patience."""
    from essg_policy.models import save_policy
    from essg_policy.policies import LearnedPolicy
    torch.manual_seed(0)
    path = save_policy(PolicyNet(PolicyConfig.for_variant(variant)), tmp_path / 'p.pt', name=variant)
    policy = LearnedPolicy.from_checkpoint(path, rules=ActingRules(min_steps=100, handover=3))   # never stops
    assert policy.uses_scan
    for _ in range(2):                                   # the second episode starts from a fresh grid
        policy.reset(0)
        for t in range(4):
            obs = _handover_obs(t, nodes=2)
            obs.feature = np.zeros(128, np.float32)
            policy.act(obs)
        assert policy.handover.handovers == 1 and policy.handover.driven == 1
    if variant == 'lssg_gssg_map':
        assert policy.handover.explorer is policy.inputs.egomap.occupancy
    else:
        assert policy.inputs.egomap is None and not policy.handover.shared
    assert (policy.handover.explorer.grid != UNKNOWN).sum() > 0
