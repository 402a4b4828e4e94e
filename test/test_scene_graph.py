"""The shared data model and its ROS conversions (images, clouds, graphs, poses)."""
import math

import numpy as np
import pytest

from essg_graph.conversions import (
    ConversionError,
    array_to_image,
    cloud_to_fields,
    fields_to_cloud,
    fusion_step_to_cdr,
    fusion_step_to_msg,
    graph_from_cdr,
    graph_key_from_cdr,
    graph_to_cdr,
    graph_to_msg,
    image_to_array,
    local_graph_from_cdr,
    local_graph_head_from_cdr,
    matrix_from_quaternion,
    msg_to_graph,
    msg_to_local_graph,
    optical_rotation,
    pose_from_xyz_yaw,
    quaternion_from_matrix,
    update_from_cdr,
    update_from_msg,
    xyz_yaw_from_pose,
)
from essg_graph.labels import OBJECT_CLASSES, PREDICATES, class_index, predicate_index
from essg_graph.scene_graph import (
    Box3D,
    DepthView,
    GraphError,
    LocalSceneGraph,
    ObjectNode,
    Relation,
    SceneGraph,
    viewpoint_key,
)


def small_graph() -> SceneGraph:
    g = SceneGraph(scene='FloorPlan1', episode=2, step=5)
    g.add_node(ObjectNode(1, 'Apple', Box3D((0, 0, 1), (0.1, 0.1, 0.1)), class_scores={'Apple': 3.0, 'Tomato': 1.0},
                          score=0.75, num_points=40, viewpoints={(0, 0, 1), (1, 0, 1)}, observed_steps=[3, 5]))
    g.add_node(ObjectNode(2, 'DiningTable', Box3D((0, 0, 0.45), (1.2, 0.8, 0.9))))
    g.add_edge(Relation(1, 2, 'on', 0.9))
    return g


def test_box_geometry():
    a = Box3D((0, 0, 0), (2, 2, 2))
    b = Box3D((1, 1, 1), (2, 2, 2))
    assert a.intersection_volume(b) == pytest.approx(1.0)
    assert a.iou(b) == pytest.approx(1 / 15)
    assert a.contains(np.array([[0.9, 0.9, 0.9], [1.1, 0, 0]])).tolist() == [True, False]
    assert a.contains(np.array([[1.1, 0, 0]]), margin=0.2).tolist() == [True]
    assert Box3D((0, 0, 0), (1, 1, 1)).gap(Box3D((3, 0, 0), (1, 1, 1))) == pytest.approx(2.0)
    assert Box3D.from_points(np.array([[0, 0, 0], [1, 2, 3]])).size == (1, 2, 3)
    with pytest.raises(GraphError):
        Box3D((0, 0, math.nan), (1, 1, 1))
    with pytest.raises(GraphError):
        Box3D((0, 0, 0), (1, -1, 1))


def test_graph_edges_must_name_nodes():
    g = small_graph()
    with pytest.raises(GraphError):
        g.add_edge(Relation(1, 99, 'on'))
    with pytest.raises(GraphError):
        g.add_edge(Relation(1, 1, 'on'))
    assert g.remove_node(2) == [Relation(1, 2, 'on', 0.9)] and not g.edges
    assert list(small_graph().by_label('Apple').nodes) == [1]


def test_node_link_json_round_trip(tmp_path):
    import networkx as nx
    g = small_graph()
    path = g.save_json(tmp_path / 'g.json')
    back = SceneGraph.load_json(path)
    assert back.nodes[1].class_scores == {'Apple': 3.0, 'Tomato': 1.0}
    assert back.nodes[1].viewpoints == {(0, 0, 1), (1, 0, 1)}
    assert back.edges[(1, 2)].predicate == 'on'
    nxg = nx.node_link_graph(g.to_node_link(), edges='links')
    assert nxg.edges[1, 2]['predicate'] == 'on' and nxg.nodes[2]['label'] == 'DiningTable'
    (tmp_path / 'bad.json').write_text('{"nodes": [{"id": 1}]}')
    with pytest.raises(GraphError):
        SceneGraph.load_json(tmp_path / 'bad.json')


def test_labels_and_predicates():
    assert len(OBJECT_CLASSES) == 117 and 'Floor' not in OBJECT_CLASSES
    assert len(PREDICATES) == 16 and PREDICATES[predicate_index('on')] == 'on'
    with pytest.raises(ValueError, match='Unicorn'):
        class_index('Unicorn')


def test_viewpoint_key_bins_grid_and_heading():
    assert viewpoint_key(0.26, -0.49, 0.1) == (1, -2, 0)
    assert viewpoint_key(0.0, 0.0, math.pi) == viewpoint_key(0.0, 0.0, -math.pi) == (0, 0, 2)


@pytest.mark.parametrize('encoding,dtype,shape', [('rgb8', np.uint8, (4, 5, 3)), ('32FC1', np.float32, (4, 5)),
                                                  ('16UC1', np.uint16, (4, 5))])
def test_image_round_trip(encoding, dtype, shape):
    arr = (np.arange(np.prod(shape)) % 250).astype(dtype).reshape(shape)
    msg = array_to_image(arr, encoding)
    assert np.array_equal(image_to_array(msg, encoding), arr)


def test_bad_images_are_rejected():
    msg = array_to_image(np.zeros((4, 5, 3), np.uint8), 'rgb8')
    with pytest.raises(ConversionError, match='expected'):
        image_to_array(msg, '32FC1')
    msg.data = msg.data[:10]
    with pytest.raises(ConversionError, match='too short'):
        image_to_array(msg)
    msg.encoding = 'yuv422'
    with pytest.raises(ConversionError, match='unsupported'):
        image_to_array(msg)


def test_cloud_round_trip():
    cols = {'x': np.arange(5, dtype=np.float32), 'y': np.ones(5, np.float32), 'z': np.zeros(5, np.float32),
            'node_id': np.array([1, 1, 2, 2, 2], np.uint32)}
    back = cloud_to_fields(fields_to_cloud(cols))
    assert all(np.array_equal(back[k], v) for k, v in cols.items())


def test_pose_conversion_round_trips_heading():
    for yaw in (0.0, math.pi / 2, math.pi, -math.pi / 2, 0.3):
        position, back = xyz_yaw_from_pose(pose_from_xyz_yaw((1, 2, 1.5), yaw))
        assert position == (1, 2, 1.5)
        assert math.isclose(math.cos(back), math.cos(yaw), abs_tol=1e-9)
        assert math.isclose(math.sin(back), math.sin(yaw), abs_tol=1e-9)
    rot = optical_rotation(math.pi / 2)
    assert np.allclose(rot[:, 2], [0, 1, 0]) and np.allclose(rot[:, 1], [0, 0, -1])  # looks +y, y down
    assert np.allclose(matrix_from_quaternion(quaternion_from_matrix(rot)), rot)


def test_graph_message_round_trip_with_local_points():
    g = small_graph()
    local = LocalSceneGraph(g, {1: np.random.default_rng(0).normal(size=(30, 3)), 2: np.zeros((0, 3))},
                            viewpoint=(0, 0, 1), camera_position=(0.0, 0.0, 1.5), camera_yaw=math.pi / 2)
    msg = graph_to_msg(g, local=local)
    back = msg_to_graph(msg)
    assert back.nodes[1].class_scores == pytest.approx({'Apple': 3.0, 'Tomato': 1.0})
    assert len(back.nodes[1].viewpoints) == 2 and back.edges[(1, 2)].score == pytest.approx(0.9)
    local_back = msg_to_local_graph(msg)
    assert np.allclose(local_back.points[1], local.points[1], atol=1e-6)
    assert len(local_back.points[2]) == 0 and local_back.viewpoint == (0, 0, 1)
    msg.points = fields_to_cloud({'x': np.zeros(2, np.float32), 'y': np.zeros(2, np.float32),
                                  'z': np.zeros(2, np.float32), 'node_id': np.array([7, 7], np.uint32)})
    with pytest.raises(ConversionError, match='not in the graph'):
        msg_to_local_graph(msg)


@pytest.mark.parametrize('frame_id', ['', 'map', 'odom', 'map_ü1'])   # every alignment of what follows
def test_episode_and_step_are_read_from_the_bytes_of_a_graph_message(frame_id):
    from rclpy.serialization import serialize_message
    g = small_graph()
    g.episode, g.step = 7, 70000
    msg = graph_to_msg(g)
    msg.header.frame_id = frame_id
    data = serialize_message(msg)
    assert graph_key_from_cdr(data) == (7, 70000)
    with pytest.raises(ConversionError):
        graph_key_from_cdr(data[:14])
    with pytest.raises(ConversionError):
        graph_key_from_cdr(b'\x01' + data[1:])   # big-endian: not what rmw_fastrtps writes


def _same_sample(data: bytes, msg) -> bool:
    """``data`` is the message rclpy would send for ``msg``: the same length (layout) and content once read back
    (rclpy leaves padding bytes uninitialised, so bytes are not compared)."""
    from rclpy.serialization import deserialize_message, serialize_message
    reference = serialize_message(msg)
    return len(data) == len(reference) and deserialize_message(data, type(msg)) == deserialize_message(reference,
                                                                                                     type(msg))


@pytest.mark.parametrize('frame_id', ['map', 'odom_ü'])
def test_the_graph_and_its_updates_written_as_cdr_are_the_messages_rclpy_would_send(frame_id):
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header

    from essg_graph.fusion import GlobalGraphFusion
    g = small_graph()
    g.scene = 'FloorPlan_212'          # odd lengths move the alignment of everything after them
    g.add_node(ObjectNode(7, 'Bed', Box3D((2.5, -1, 0.3), (2.0, 1.6, 0.6)), class_scores={'Bed': 1.5}, score=1.0,
                          num_points=3, observed_steps=[5]))
    g.add_edge(Relation(7, 2, 'next_to', 0.33))
    stamp = Time(sec=12, nanosec=34)
    pose = pose_from_xyz_yaw((1.0, 2.0, 1.5), 0.7)
    msg = graph_to_msg(g, header=Header(stamp=stamp, frame_id=frame_id))
    msg.camera_pose, msg.episode, msg.step = pose, 9, 99
    assert _same_sample(graph_to_cdr(g, stamp=stamp, frame_id=frame_id, episode=9, step=99, camera_pose=pose), msg)
    assert _same_sample(graph_to_cdr(SceneGraph()), graph_to_msg(SceneGraph()))   # empty; zero stamp

    fusion = GlobalGraphFusion()
    rng = np.random.default_rng(0)
    for step, objects in enumerate([[('Apple', (0, 0, 1)), ('Bowl', (1, 0, 1))], [('Apple', (0, 0, 1.02))]]):
        local = SceneGraph(scene='S', episode=1, step=step)
        points = {}
        for i, (label, center) in enumerate(objects, 1):
            points[i] = rng.uniform(np.array(center) - 0.1, np.array(center) + 0.1, size=(300, 3))
            local.add_node(ObjectNode(i, label, Box3D.from_points(points[i]), class_scores={label: 1.0}))
        if len(objects) > 1:
            local.add_edge(Relation(1, 2, 'next_to', 0.8))
        result = fusion.fuse(LocalSceneGraph(local, points, (step, 0, 0)), step=step)
        assert result.node_ops
        assert _same_sample(fusion_step_to_cdr(result, stamp=stamp, frame_id=frame_id),
                            fusion_step_to_msg(result, header=Header(stamp=stamp, frame_id=frame_id)))
        # and read back from bytes (the captioner's raw subscription) as from the message
        msg = fusion_step_to_msg(result, header=Header(stamp=stamp, frame_id=frame_id))
        for data in (fusion_step_to_cdr(result, stamp=stamp, frame_id=frame_id), serialize_message(msg)):
            assert update_from_cdr(data) == update_from_msg(msg)
        assert [op for op, _, _ in update_from_msg(msg).node_ops] == [int(o.op) for o in result.node_ops]
    data = fusion_step_to_cdr(result, stamp=stamp, frame_id=frame_id)
    for bad in (data[:40], data[:-3], b'\x00\x01\x00\x00' + b'\xff' * 40):
        with pytest.raises(ConversionError):
            update_from_cdr(bad)


def test_a_graph_is_read_from_its_bytes_as_from_the_message():
    from rclpy.serialization import deserialize_message, serialize_message

    from essg_interfaces.msg import SceneGraph as SceneGraphMsg
    g = small_graph()
    g.add_node(ObjectNode(3, 'Mug_ü', Box3D((1, 1, 1), (0.1, 0.1, 0.1)), class_scores={'Mug': 2.0, 'Cup': 0.5},
                          score=0.8, num_points=12, viewpoints={(0, 0, 0), (1, 1, 1), (2, 2, 2)}))
    g.add_edge(Relation(3, 2, 'on', 0.25))
    local = LocalSceneGraph(g, {1: np.ones((4, 3)), 2: np.zeros((0, 3)), 3: np.zeros((2, 3))}, viewpoint=(0, 0, 1),
                            camera_position=(0.0, 0.0, 1.5), camera_yaw=0.3)
    for data in (graph_to_cdr(g, frame_id='map'), serialize_message(graph_to_msg(g, local=local))):
        back, reference = graph_from_cdr(data), msg_to_graph(deserialize_message(data, SceneGraphMsg))
        assert (back.scene, back.episode, back.step) == (g.scene, g.episode, g.step)
        assert back.nodes == reference.nodes and list(back.edges.items()) == list(reference.edges.items())
    assert graph_from_cdr(graph_to_cdr(SceneGraph())).nodes == {}
    data = graph_to_cdr(g)
    for bad in (data[:60], b'\x00\x01\x00\x00' + b'\xff' * 40, b'\x01' + data[1:]):
        with pytest.raises(ConversionError):
            graph_from_cdr(bad)
    del g.nodes[2]                                   # an edge that names a node the message lacks
    with pytest.raises(ConversionError, match='not in the graph'):
        graph_from_cdr(graph_to_cdr(g))


def _same_local(a: LocalSceneGraph, b: LocalSceneGraph) -> bool:
    views = (a.view is None and b.view is None) or (
        a.view is not None and b.view is not None and a.view.binning == b.view.binning
        and all(np.array_equal(getattr(a.view, k), getattr(b.view, k), equal_nan=True)
                for k in ('depth', 'K', 'rotation', 'position')))
    return (a.graph.nodes == b.graph.nodes and list(a.graph.edges.items()) == list(b.graph.edges.items())
            and (a.graph.scene, a.graph.episode, a.graph.step) == (b.graph.scene, b.graph.episode, b.graph.step)
            and sorted(a.points) == sorted(b.points) and all(a.points[k].tobytes() == b.points[k].tobytes()
                                                             for k in a.points)
            and (a.viewpoint, a.camera_position, a.camera_yaw) == (b.viewpoint, b.camera_position, b.camera_yaw)
            and views)


@pytest.mark.parametrize('frame_id', ['map', 'odom_ü'])
def test_a_local_graph_written_and_read_as_cdr_is_the_message_rclpy_sends_and_reads(frame_id):
    """What perception publishes (graph_to_cdr with the LSSG) and global_graph reads (local_graph_from_cdr)."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Header

    from essg_interfaces.msg import SceneGraph as SceneGraphMsg
    rng = np.random.default_rng(4)
    depth = rng.uniform(0.5, 4.0, (10, 13)).astype(np.float32)
    depth[2, 3] = np.nan
    view = DepthView(depth=depth, K=np.array([[40.0, 0, 38.5], [0, 40.0, 29.5], [0, 0, 1]]),
                     rotation=optical_rotation(0.7), position=np.array([1.0, 2.0, 1.5]), binning=6)
    g = small_graph()
    g.scene, g.episode, g.step = 'FloorPlan_ü', 3, 17
    stamp = Time(sec=12, nanosec=345)
    none = np.zeros((0, 3))
    for points in ({1: rng.normal(size=(30, 3)), 2: rng.normal(size=(5, 3))}, {1: none, 2: none}):
        for v in (view, None):
            local = LocalSceneGraph(g, points, viewpoint=(4, 5, 1), camera_position=(1.0, 2.0, 1.5), camera_yaw=0.7,
                                    view=v)
            msg = graph_to_msg(g, header=Header(stamp=stamp, frame_id=frame_id), local=local)
            data = graph_to_cdr(g, stamp=stamp, frame_id=frame_id, local=local)
            assert _same_sample(data, msg)
            reference = msg_to_local_graph(deserialize_message(serialize_message(msg), SceneGraphMsg))
            for raw in (data, serialize_message(msg)):
                head, back = local_graph_from_cdr(raw)
                assert _same_local(back, reference)
                assert (head.stamp, head.frame_id, head.episode, head.step, head.scene) == ((12, 345), frame_id, 3,
                                                                                            17, 'FloorPlan_ü')
                assert xyz_yaw_from_pose(msg.camera_pose) == ((1.0, 2.0, 1.5), back.camera_yaw)


def test_a_bad_local_graph_in_bytes_fails_as_the_message_does():
    from rclpy.serialization import serialize_message
    g = small_graph()
    local = LocalSceneGraph(g, {1: np.ones((4, 3)), 2: np.zeros((0, 3))}, viewpoint=(0, 0, 1))
    msg = graph_to_msg(g, local=local)
    cloud = bytearray(msg.points.data)
    cloud[0:4] = np.float32(np.nan).tobytes()
    msg.points.data = bytes(cloud)
    with pytest.raises(ConversionError, match='NaN'):
        msg_to_local_graph(msg)
    with pytest.raises(ConversionError, match='NaN'):
        local_graph_from_cdr(serialize_message(msg))
    stray = graph_to_msg(g, local=local)
    stray.nodes[0].id, stray.edges = 42, []      # its points still name node 1
    with pytest.raises(ConversionError, match=r'not in the graph: \[1\]'):
        local_graph_from_cdr(serialize_message(stray))
    data = graph_to_cdr(g, episode=4, step=9, local=local)
    assert (local_graph_head_from_cdr(data[:80]).episode, local_graph_head_from_cdr(data[:80]).step) == (4, 9)
    for bad in (data[:80], data[:-30], b'\x00\x01\x00\x00' + b'\xff' * 60, b'\x01' + data[1:]):
        with pytest.raises(ConversionError):
            local_graph_from_cdr(bad)
    with pytest.raises(ConversionError):
        local_graph_head_from_cdr(data[:14])


def test_depth_view_bins_to_the_nearest_return_and_survives_the_message():
    depth = np.full((12, 12), 3.0, np.float32)
    depth[0, 0], depth[5, 5], depth[6:, 6:] = 1.0, np.nan, np.nan
    K = np.array([[6.0, 0.0, 5.5], [0.0, 6.0, 5.5], [0.0, 0.0, 1.0]])
    view = DepthView.from_depth(depth, K, optical_rotation(0.3, 0.1), np.array([1.0, 2.0, 1.5]), binning=3)
    assert view.depth.shape == (4, 4) and view.depth[0, 0] == 1.0 and view.depth[1, 1] == 3.0   # nearest return
    assert np.isnan(view.depth[2:, 2:]).all() and view.pixel_area == 9
    ahead = view.position + view.rotation @ np.array([0.0, 0.0, 2.0])     # on the optical axis, 2 m away
    left = view.position + view.rotation @ np.array([-1.0, 0.0, 2.0])     # half a frame to the left
    row, col, z = view.project(np.stack([ahead, left, view.position - view.rotation @ np.array([0.0, 0.0, 1.0])]))
    assert (row[0], col[0]) == (2, 2) and z[0] == pytest.approx(2.0) and (row[1], col[1]) == (2, 0)
    assert row[2] == col[2] == -1                                          # behind the camera
    local = LocalSceneGraph(SceneGraph(), {}, (0, 0, 0), view=view)
    back = msg_to_local_graph(graph_to_msg(local.graph, local=local)).view
    assert back.binning == 3 and np.array_equal(np.isnan(back.depth), np.isnan(view.depth))
    assert np.allclose(np.nan_to_num(back.depth), np.nan_to_num(view.depth)) and np.allclose(back.K, K)
    assert np.allclose(back.rotation, view.rotation, atol=1e-6) and np.allclose(back.position, view.position)
    bare = LocalSceneGraph(SceneGraph(), {}, (0, 0, 0))
    assert msg_to_local_graph(graph_to_msg(bare.graph, local=bare)).view is None
