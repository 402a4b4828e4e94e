"""Multi-process test harness: isolated ROS domains, node processes, and waiting on the graph.

Used by the project's pytest fixtures (test/conftest.py) and usable in a user's own tests:

    with isolated_domain() as env:              # own ROS_DOMAIN_ID, localhost-only discovery
        with NodeProcesses(env) as nodes, RosProbe(env) as probe:
            nodes.start('essg_graph', 'global_graph', params={'frame_id': 'map'})
            probe.wait_for_publisher('/essg/global_graph')
            msg = probe.wait_for_message('/essg/global_graph', SceneGraph)

Nothing here sleeps for a fixed time: every wait polls the ROS graph until a condition
holds or a timeout expires (the error then says what was being waited for).
"""
from __future__ import annotations

import fcntl
import os
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from essg_bringup.errors import EssgBringupError
from essg_bringup.launch_config import NodeSpec
from essg_bringup.launcher import node_command
from essg_bringup.process import ManagedProcess, stop_all
from essg_graph.conversions import array_to_image, pose_from_xyz_yaw
from essg_interfaces.msg import NavAction, RGBDFrame
from essg_interfaces.srv import ResetEpisode
from essg_sim_bridge.actions import decode_action

# Fast DDS ports are 7400 + 250 * domain (+ offsets); ids up to 101 are valid on Linux.
DOMAIN_RANGE = range(20, 100)
_LOCK_DIR = Path(tempfile.gettempdir()) / 'essg-ros-domains'


class HarnessError(EssgBringupError, AssertionError):
    """A wait timed out or a node process misbehaved (an AssertionError, so pytest shows it well)."""


@contextmanager
def isolated_domain() -> Iterator[dict[str, str]]:
    """Reserve a ROS_DOMAIN_ID no other process on this machine holds; yield the environment.

    The reservation is an flock on a file per domain, so concurrent pytest runs (and CI jobs
    on one machine) never share a domain; it is released when the block ends, even on a crash.
    """
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = os.getpid() % len(DOMAIN_RANGE)
    for offset in range(len(DOMAIN_RANGE)):
        domain = DOMAIN_RANGE[(start + offset) % len(DOMAIN_RANGE)]
        handle = open(_LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        env = dict(os.environ)
        env.update({'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                    'ROS_STATIC_PEERS': '', 'PYTHONUNBUFFERED': '1'})
        env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; the range above replaces it
        try:
            yield env
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    raise HarnessError(f'no free ROS domain in {DOMAIN_RANGE}')


def wait_until(condition: Callable[[], Any], timeout: float, what: str, interval: float = 0.05) -> Any:
    """Poll ``condition`` until it returns a truthy value; raise HarnessError naming ``what``."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise HarnessError(f'timed out after {timeout:.1f} s waiting for {what}')
        time.sleep(interval)


class NodeProcesses:
    """Node executables started as processes in one environment; all stopped on exit."""

    def __init__(self, env: Mapping[str, str], *, sink=None):
        self.env = dict(env)
        self.sink = sink
        self.processes: list[ManagedProcess] = []
        self._tmp = tempfile.TemporaryDirectory(prefix='essg-test-')

    def __enter__(self) -> NodeProcesses:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self, package: str = '', executable: str = '', *, name: str | None = None,
              params: Mapping[str, Any] | None = None, param_files: list[str] | None = None,
              remappings: Mapping[str, str] | None = None, arguments: list[str] | None = None,
              cmd: list[str] | None = None, env: Mapping[str, str] | None = None) -> ManagedProcess:
        """Start an installed node (package, executable) or any ``cmd`` taking --ros-args."""
        spec = NodeSpec(package=package, executable=executable, cmd=list(cmd or []),
                        name=name or executable or Path(cmd[0] if cmd else 'node').stem,
                        inline_params=dict(params or {}),
                        param_files=[Path(p) for p in param_files or []],
                        remappings=dict(remappings or {}), arguments=list(arguments or []))
        full_env = dict(self.env)
        full_env.update(env or {})
        proc = ManagedProcess(spec.name, node_command(spec, Path(self._tmp.name)),
                              env=full_env, sink=self.sink).start()
        self.processes.append(proc)
        return proc

    def assert_alive(self) -> None:
        """HarnessError, with its last output, when a started node has exited."""
        for proc in self.processes:
            if not proc.alive():
                raise HarnessError(f'{proc.name} exited with code {proc.poll()}:\n{proc.output()[-3000:]}')

    def stop(self) -> dict[str, int]:
        """Stop every started node (SIGINT first) and remove the parameter files; return the exit code per node."""
        codes = stop_all(self.processes)
        self.processes = []
        self._tmp.cleanup()
        return codes

    def logs(self) -> str:
        """The last output of every started node, one section per node."""
        return '\n'.join(f'--- {p.name} ---\n{p.output()[-4000:]}' for p in self.processes)


class RosProbe:
    """An rclpy node in the test process, on the test's domain, spinning in a thread."""

    def __init__(self, env: Mapping[str, str], name: str = 'essg_test_probe'):

        self._rclpy = rclpy
        # discovery range is read from the environment at init: set it for this process too
        for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS'):
            os.environ[key] = env.get(key, '')
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(env['ROS_DOMAIN_ID']))
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self._clients: dict[tuple, Any] = {}   # one client per (service, type): see call()
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down mid-spin
                if self.context.ok():
                    raise
                return

    def __enter__(self) -> RosProbe:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Shut down the executor, the node and the probe's context, and join the spinning thread."""
        if self.context.ok():
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
            self._rclpy.shutdown(context=self.context)
        self._spinner.join(timeout=2.0)

    # graph waits ------------------------------------------------------------------------------
    def wait_for_node(self, name: str, timeout: float = 30.0) -> None:
        """Wait until node ``name`` is in the ROS graph; HarnessError after ``timeout`` s."""
        fqn = name if name.startswith('/') else '/' + name
        wait_until(lambda: fqn in {(ns.rstrip('/') + '/' + n)
                                   for n, ns in self.node.get_node_names_and_namespaces()},
                   timeout, f'node {fqn} in the ROS graph')

    def wait_for_publisher(self, topic: str, timeout: float = 30.0) -> None:
        """Wait until ``topic`` has a publisher; HarnessError after ``timeout`` s."""
        wait_until(lambda: self.node.count_publishers(topic) > 0, timeout, f'a publisher on {topic}')

    def wait_for_subscriber(self, topic: str, timeout: float = 30.0) -> None:
        """Wait until ``topic`` has a subscriber; HarnessError after ``timeout`` s."""
        wait_until(lambda: self.node.count_subscribers(topic) > 0, timeout, f'a subscriber on {topic}')

    def subscribe(self, topic: str, msg_type: type, qos: Any = 10, *, callback: Callable[[Any], Any] | None = None,
                  wait_for_publishers: int = 0, timeout: float = 30.0, raw: bool = False) -> list:
        """Collect every message of ``topic`` (or ``callback(message)``) into the returned list.

        With ``wait_for_publishers``, return only once that many publishers are matched, so
        nothing published from then on is missed. ``raw``: the serialised bytes instead of
        messages (rclpy does not build the message: a large one costs ms to take).
        """
        received: list = []
        convert = callback or (lambda m: m)
        with self._lock:
            sub = self.node.create_subscription(msg_type, topic, lambda m: received.append(convert(m)), qos, raw=raw)
        if wait_for_publishers:
            wait_until(lambda: sub.get_publisher_count() >= wait_for_publishers, timeout,
                       f'{wait_for_publishers} publisher(s) matching our subscription on {topic}')
        return received

    def wait_for_message(self, topic: str, msg_type: type, *, predicate: Callable[[Any], bool] | None = None,
                         timeout: float = 30.0, qos: Any = 10) -> Any:
        """The first message on ``topic`` (satisfying ``predicate``) received after this call."""
        received = self.subscribe(topic, msg_type, qos)
        return wait_until(lambda: next((m for m in list(received) if predicate is None or predicate(m)), None),
                          timeout, f'a message on {topic}')

    def publisher(self, topic: str, msg_type: type, qos: Any = 10, *, wait_for_subscribers: int = 1,
                  timeout: float = 30.0):
        """A publisher that is already matched with ``wait_for_subscribers`` subscriptions."""
        with self._lock:
            pub = self.node.create_publisher(msg_type, topic, qos)
        wait_until(lambda: pub.get_subscription_count() >= wait_for_subscribers, timeout,
                   f'{wait_for_subscribers} subscriber(s) matching our publisher on {topic}')
        return pub

    def client(self, service: str, srv_type: type):
        """This probe's client of ``service`` (made once and kept: made early, before the first call, it has
        been discovered both ways by the time of that call, see call())."""
        with self._lock:
            client = self._clients.get((service, srv_type))
            if client is None:
                client = self._clients[(service, srv_type)] = self.node.create_client(srv_type, service)
        return client

    def call(self, service: str, srv_type: type, request: Any, timeout: float = 30.0, *,
             retry_after: float | None = None) -> Any:
        """Call a service once it is available; return the response.

        ``retry_after`` (idempotent services only): send the request again when no response came in that
        many seconds. A server can drop its response while its reply writer has not matched a new client
        yet ("failed to send response (timeout)", a Fast DDS start-up race); each client is made once per
        service and kept, so the race is only run once.
        """
        client = self.client(service, srv_type)
        wait_until(client.service_is_ready, timeout, f'service {service}')
        deadline = time.monotonic() + timeout
        while True:
            future = client.call_async(request)
            left = deadline - time.monotonic()
            try:
                wait_until(future.done, max(left if retry_after is None else min(retry_after, left), 0.0),
                           f'the response of {service}')
                return future.result()
            except HarnessError:
                if retry_after is None or time.monotonic() >= deadline:
                    raise
                client.remove_pending_request(future)


def drive_fixed_path(probe: RosProbe, actions_pub, graphs: list, scene: str, start: tuple[int, int, int],
                     actions: list[int], timeout: float = 60.0):
    """Reset ``scene`` at grid cell ``start`` (x, y, heading) and take ``actions`` in lock-step: each
    one after the global graph of its step arrived in ``graphs`` (a probe subscription). Returns
    the global graph message of the last step."""
    reply = probe.call('/essg/reset_episode', ResetEpisode,
                       ResetEpisode.Request(scene=scene, start_x=start[0] * 0.25, start_y=start[1] * 0.25,
                                            start_yaw=start[2] * 1.5707963), timeout=timeout)
    assert reply.success, reply.message
    for step, index in enumerate(actions):
        wait_until(lambda s=step: any(g.episode == reply.episode and g.step == s for g in list(graphs)), timeout,
                   f'the global graph of step {step}')
        move, rotate = decode_action(index)
        actions_pub.publish(NavAction(episode=reply.episode, step=step, move=move, rotate=rotate, policy='test'))
    last = wait_until(lambda: next((g for g in list(graphs) if g.step == len(actions)), None), timeout,
                      'the last graph')
    return last


def frame_msg(obs, episode: int = 1, step: int = 0) -> RGBDFrame:
    """The RGBDFrame of a simulator observation (level camera, map frame, RelCls instances): what a test
    or bench publishes in place of sim_bridge."""
    msg = RGBDFrame(episode=episode, step=step, scene=obs.scene)
    msg.header.frame_id = 'map'
    msg.rgb = array_to_image(obs.rgb, 'rgb8')
    msg.depth = array_to_image(obs.depth, '32FC1')
    msg.instances = array_to_image(obs.instances, '16UC1')
    ids = sorted(obs.instance_labels)
    msg.instance_ids = ids
    msg.instance_labels = [obs.instance_labels[i] for i in ids]
    msg.instance_object_ids = [obs.instance_object_ids[i] for i in ids]
    msg.camera_info.k = np.asarray(obs.K, float).ravel().tolist()
    msg.camera_info.width, msg.camera_info.height = obs.rgb.shape[1], obs.rgb.shape[0]
    msg.camera_pose = pose_from_xyz_yaw(obs.camera_position, obs.camera_yaw)
    return msg


def node_pid(root: int, name: str) -> int | None:
    """The pid of the live descendant of process ``root`` that runs node ``name`` (its command has
    ``__node:=name``); None when there is none (not started yet, or respawning)."""
    try:
        children = psutil.Process(root).children(recursive=True)
    except psutil.Error:
        return None
    for child in children:
        try:
            if f'__node:={name}' in child.cmdline() and child.status() != psutil.STATUS_ZOMBIE:
                return child.pid
        except psutil.Error:
            continue
    return None
