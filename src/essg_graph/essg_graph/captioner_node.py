"""The captioner node: streams English captions of the global scene graph as it grows.

Subscribes ``essg/global_graph`` (reliable, transient local) and ``essg/graph_update``; publishes
``essg/caption_delta`` (the new sentences of a step) and ``essg/caption`` (the whole caption of the
episode so far, latched), both ``std_msgs/String``. The captioning itself is
``essg_graph.captioning.Captioner``; this module only wires it to ROS.

Each step is captioned as soon as the first of its two messages arrives: the full graph, or
the update applied to the graph held from the step before (so a step is not lost when the
latched graph topic, depth 1, skips one). A repeated or late message of a captioned step only
adds what it shows beyond what was said (usually nothing). A new episode number resets the
caption. Malformed messages are logged and dropped.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

from rclpy.node import Node
from std_msgs.msg import String

from essg_common.components import Component
from essg_common.config import Config, param
from essg_common.errors import EssgError
from essg_common.node_runner import run_component
from essg_common.parameters import declare_params
from essg_common.qos import LATCHED, UPDATES
from essg_graph.captioning import Captioner, CaptionError, validate_graph
from essg_graph.conversions import (
    ConversionError,
    GraphUpdate,
    graph_from_cdr,
    graph_key_from_cdr,
    msg_to_rooms,
    update_from_cdr,
)
from essg_graph.scene_graph import GraphError, SceneGraph
from essg_interfaces.msg import EdgeOperation, NodeOperation, RoomArray, SceneGraphUpdate
from essg_interfaces.msg import SceneGraph as SceneGraphMsg

_SETS_NODE = (NodeOperation.ADD, NodeOperation.UPDATE, NodeOperation.REPLACE)
_SETS_EDGE = (EdgeOperation.ADD, EdgeOperation.UPDATE, EdgeOperation.REPLACE)


@dataclass(frozen=True)
class CaptionerParams(Config):
    """The captioner node's parameters (ros2_ws/params/captioner.yaml)."""

    comparisons: bool = param(False, 'also say size and height comparisons (bigger than, higher than); off: '
                              'captions stay readable')
    max_relation_sentences: int = param(0, 'at most this many relation sentences per step (the rest is said in '
                                        'later steps); 0: no limit', low=0)
    publish_empty_deltas: bool = param(False, 'publish an empty caption_delta for a step that adds nothing, or '
                                       'was skipped (one message per step)')


def apply_update(graph: SceneGraph, update: GraphUpdate) -> SceneGraph:
    """A copy of ``graph`` with the operations of a graph update applied (conversions.update_from_cdr /
    update_from_msg).

    Raises ConversionError naming the operation that cannot be applied; ``graph`` is unchanged.
    """
    out = SceneGraph(nodes=dict(graph.nodes), edges=dict(graph.edges), scene=graph.scene,
                     episode=update.episode, step=update.step)
    for op, node, _previous in update.node_ops:
        if op == NodeOperation.REMOVE:
            out.remove_node(node.id)
        elif op in _SETS_NODE:
            out.add_node(node)
        else:
            raise ConversionError(f'node operation {op} on node {node.id} is not ADD/UPDATE/REPLACE/REMOVE')
    for op, rel, _previous in update.edge_ops:
        key = (rel.subject, rel.object)
        if op == EdgeOperation.REMOVE:
            out.edges.pop(key, None)
        elif op in _SETS_EDGE:
            try:
                out.add_edge(rel)
            except GraphError as exc:
                raise ConversionError(str(exc)) from None
        else:
            raise ConversionError(f'edge operation {op} on edge {key} is not ADD/UPDATE/REPLACE/REMOVE')
    return out


NO_ROOMS: list = []   # one room: the captioner guesses its type


class CaptionerNode(Node):
    """essg/global_graph + essg/graph_update -> essg/caption_delta + essg/caption."""

    def __init__(self, **node_kwargs) -> None:
        super().__init__('captioner', **node_kwargs)
        p = declare_params(self, CaptionerParams)
        self.publish_empty = p.publish_empty_deltas
        self.captioner = Captioner(comparisons=p.comparisons, max_relation_sentences=p.max_relation_sentences or None)
        self.episode: int | None = None
        self.step = -1                  # the last captioned step of the episode
        self.graph = SceneGraph()      # the graph of that step (the base the next update applies to)
        self.delta_pub = self.create_publisher(String, 'essg/caption_delta', UPDATES)
        self.caption_pub = self.create_publisher(String, 'essg/caption', LATCHED)
        # raw: read from its bytes (graph_from_cdr), not built as ~750 rclpy messages per step
        self.create_subscription(SceneGraphMsg, 'essg/global_graph', self.on_graph, LATCHED, raw=True)
        self.create_subscription(SceneGraphUpdate, 'essg/graph_update', self.on_update, UPDATES, raw=True)
        # a house's floor plan: objects are then introduced per room
        self.floor_plan: tuple[str, list] = ('', NO_ROOMS)
        self.rooms_in_use: list = NO_ROOMS
        self.create_subscription(RoomArray, 'essg/rooms', self.on_rooms, LATCHED)
        self.get_logger().info('captioning essg/global_graph and essg/graph_update (rooms from essg/rooms)')

    def on_rooms(self, msg: RoomArray) -> None:
        """Handle an essg/rooms message: the floor plan of its scene (a malformed one is logged, dropped)."""
        try:
            self.floor_plan = (msg.scene, msg_to_rooms(msg))
        except ConversionError as exc:
            self.get_logger().error(f'dropped floor plan of {msg.scene!r}: {exc}')

    # inputs --------------------------------------------------------------------------------------
    def on_graph(self, msg: bytes) -> None:
        """Handle an essg/global_graph message (its bytes, read by graph_from_cdr): caption the graph (a
        malformed or stale one is logged, dropped)."""
        try:
            graph = graph_from_cdr(msg)
            validate_graph(graph)
        except EssgError as exc:
            try:
                where = 'episode {}, step {}'.format(*graph_key_from_cdr(msg))
            except EssgError:
                where = 'unreadable'
            self.get_logger().error(f'dropped global graph ({where}): {exc}')
            return
        if not self._accept(graph.episode, graph.step, 'global graph'):
            return
        self._caption(graph)

    def on_update(self, msg: bytes) -> None:
        """Handle an essg/graph_update message (its bytes, read by update_from_cdr): apply it to the last graph
        and caption the result."""
        try:
            episode, step = graph_key_from_cdr(msg)   # an update begins as a graph does: header, episode, step
        except EssgError as exc:
            self.get_logger().error(f'dropped graph update (unreadable): {exc}')
            return
        if episode == self.episode and step <= self.step:
            return  # the step was captioned from its full graph already
        try:
            update = update_from_cdr(msg)
        except EssgError as exc:
            self.get_logger().error(f'dropped graph update (episode {episode}, step {step}): {exc}')
            return
        base = self.graph if episode == self.episode else SceneGraph()
        try:
            graph = apply_update(base, update)
            validate_graph(graph)
        except EssgError as exc:
            self.get_logger().error(f'dropped graph update (episode {episode}, step {step}): {exc}')
            return
        if self._accept(episode, step, 'graph update'):
            self._caption(graph)

    def _accept(self, episode: int, step: int, what: str) -> bool:
        """Reset on a new episode; refuse a step older than the one captioned."""
        if episode != self.episode:
            if self.episode is not None:
                self.get_logger().info(f'episode {episode} starts: caption reset')
            self.captioner.reset()
            self.episode, self.step = episode, -1
            return True
        if step < self.step:
            self.get_logger().warn(f'dropped {what} of step {step}: step {self.step} is captioned already')
            return False
        return True

    # output --------------------------------------------------------------------------------------
    def _caption(self, graph: SceneGraph) -> None:
        new_step = graph.step > self.step
        scene, rooms = self.floor_plan
        # the latest plan (sim_bridge sends one at every reset), unless the graph names another scene:
        # a graph built from an update alone has no scene name
        rooms = rooms if graph.scene in ('', scene) else NO_ROOMS
        if rooms is not self.rooms_in_use:   # a new scene, or its plan came after the episode's first graph
            self.captioner.set_rooms(rooms)
            self.rooms_in_use = rooms
        try:
            sentences = self.captioner.update(graph)
        except CaptionError as exc:  # validated before: a bug if it happens, still no crash
            self.get_logger().error(f'cannot caption step {graph.step}: {exc}')
            return
        first = self.step < 0
        if new_step and self.publish_empty and not first:
            # steps whose own messages came after a later step's (a loaded machine): their content
            # is in this delta; an empty one each keeps one delta per step, in order
            for _ in range(self.step + 1, graph.step):
                self.delta_pub.publish(String(data=''))
        self.graph, self.step = graph, max(self.step, graph.step)
        if sentences or (new_step and self.publish_empty):
            self.delta_pub.publish(String(data=' '.join(sentences)))
        if sentences or first:
            self.caption_pub.publish(String(data=self.captioner.caption))
        if sentences:
            self.get_logger().info(f'episode {self.episode} step {graph.step}: {" ".join(sentences)}')


COMPONENT = Component(CaptionerNode, 'captioner', config_errors=(EssgError,))


def main(args=None) -> int:
    """Run the captioner node until shutdown; return the process exit status."""
    return run_component(COMPONENT, args)


if __name__ == '__main__':
    sys.exit(main())
