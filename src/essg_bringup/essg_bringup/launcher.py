"""Start the nodes of a launch file as separate processes: our stand-in for `ros2 launch`.

Each node runs as its installed executable (``<prefix>/lib/<package>/<executable>``, where
``ros2 run`` looks), with ``--ros-args`` for its name, parameters and remappings. The
launcher waits until every node is visible in the ROS graph, forwards each process's log
lines prefixed with the node name, and shuts all of them down (SIGINT, then SIGTERM, then
SIGKILL) on Ctrl-C, on SIGTERM, or as soon as a required node exits for good. Children die
with the launcher even if it is killed (PR_SET_PDEATHSIG), so no orphan survives.

Every death of a node after the graph is up is reported (``[launch] ... died: killed by signal 9
(SIGKILL) ...``, also in :attr:`Launcher.deaths`): a node with ``respawn: true`` is started again
after ``respawn_delay`` seconds, at most ``respawn_max_retries`` times (ROS launch's respawn
options); then a required node ends the launch, a non-required one is left stopped. The exit
status of a launch ended by a node is shell-style: the node's exit code, or 128 + N when it
was killed by signal N. Each launch gives its nodes a state directory of their own
(``ESSG_STATE_DIR``, kept across respawns, removed at the end): global_graph persists its
graph there, so a respawned global_graph continues with it (docs/fusion.md).
"""
from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import rclpy
import yaml
from rclpy.node import Node

from essg_bringup.errors import EssgBringupError
from essg_bringup.launch_config import LaunchConfig, NodeSpec
from essg_bringup.process import ManagedProcess, ProcessError, stop_all

STATE_ENV = 'ESSG_STATE_DIR'   # the launch's state directory, given to every node


class LaunchError(EssgBringupError):
    """A node could not be found, started, or did not come up in time.

    ``exit_code``: the shell-style status of a node that died before the graph was up (0: none).
    """

    def __init__(self, message: str, exit_code: int = 0):
        super().__init__(message)
        self.exit_code = exit_code


CONTAINER = 'container'   # the process name of the composed nodes (--compose)


def find_executable(package: str, executable: str) -> Path:
    """Find ``lib/<package>/<executable>`` under the AMENT_PREFIX_PATH prefixes."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes:
        candidate = Path(prefix) / 'lib' / package / executable
        if candidate.is_file():
            return candidate
    raise LaunchError(f'executable {executable!r} of package {package!r} not found under '
                      f'AMENT_PREFIX_PATH ({len(prefixes)} prefixes); did you build and source env.sh?')


def node_command(spec: NodeSpec, param_dir: Path, use_sim_time: bool | None = None) -> list[str]:
    """The command line of one node: executable, its arguments, then --ros-args."""
    if spec.cmd:
        cmd = list(spec.cmd)
    else:
        exe = find_executable(spec.package, spec.executable)
        cmd = [str(exe)] if os.access(exe, os.X_OK) else [sys.executable, str(exe)]
    cmd += spec.arguments + ['--ros-args', '-r', f'__node:={spec.name}']
    if spec.namespace.strip('/'):
        cmd += ['-r', f'__ns:=/{spec.namespace.strip("/")}']
    for file in spec.param_files:
        cmd += ['--params-file', str(file)]
    inline = dict(spec.inline_params)
    if use_sim_time is not None:
        inline.setdefault('use_sim_time', use_sim_time)
    if inline:
        file = param_dir / f'{spec.name}.yaml'
        file.write_text(yaml.safe_dump({spec.fqn: {'ros__parameters': inline}}))
        cmd += ['--params-file', str(file)]
    for src, dst in spec.remappings.items():
        cmd += ['-r', f'{src}:={dst}']
    return cmd


def describe_exit(code: int) -> str:
    """``'exited with code 3'`` or ``'killed by signal 9 (SIGKILL)'`` for a Popen return code."""
    if code >= 0:
        return f'exited with code {code}'
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = 'unknown signal'
    return f'killed by signal {-code} ({name})'


def shell_code(code: int) -> int:
    """The exit status a shell reports for a Popen return code: the code, or 128 + N for signal N."""
    return code if code >= 0 else 128 - code


@dataclass
class Death:
    """One exit of a node process while the launch was running, and what the launcher did about it."""

    name: str
    pid: int
    code: int            # Popen return code: the exit code, or -N when killed by signal N
    action: str          # 'respawned', 'shutdown' (a required node: the launch ends), 'left stopped'
    respawn: int = 0     # the respawn this death asked for (1 = the first), 0 when none

    @property
    def respawned(self) -> bool:
        """Whether the launcher started the node again."""
        return self.action == 'respawned'

    def describe(self) -> str:
        """What happened, in words (the launcher's log line)."""
        return f'{self.name} (pid {self.pid}) {describe_exit(self.code)}'


class Launcher:
    """Run the nodes of a launch configuration; a context manager that always cleans up.

    >>> with Launcher(config) as launch:   # doctest: +SKIP
    ...     launch.wait_until_up()
    ...     code = launch.spin()           # until Ctrl-C, a required node exits, or its respawns ran out

    A caller that runs its own loop (``essg demo``) calls :meth:`supervise` in it instead of
    :meth:`spin`: it reports deaths, respawns, and says when the launch has to end.
    """

    def __init__(self, config: LaunchConfig, *, sink: TextIO | None = sys.stdout,
                 env: Mapping[str, str] | None = None, up_timeout: float = 60.0, compose: bool = False):
        self.config = config
        self.compose = compose
        self._container: NodeSpec | None = None
        self.sink = sink
        self.env = dict(os.environ if env is None else env)
        self.up_timeout = up_timeout
        self.processes: list[ManagedProcess] = []
        self.deaths: list[Death] = []
        self._tmp = tempfile.TemporaryDirectory(prefix='essg-launch-')
        self.state_dir = Path(self.env.get(STATE_ENV) or Path(self._tmp.name) / 'state')
        self.env[STATE_ENV] = str(self.state_dir)
        self._commands: dict[str, tuple[list[str], dict[str, str]]] = {}
        self._respawns: dict[str, int] = {}            # node -> respawns so far
        self._due: dict[str, float] = {}               # node -> monotonic time of its pending respawn
        self._handled: set[int] = set()                # pids whose exit was dealt with
        self._stop_requested = False
        self._stopping = False
        self.exit_reason = ''
        self.exit_code: int | None = None

    def __enter__(self) -> Launcher:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown()

    def log(self, message: str) -> None:
        """Write ``[launch] message`` to the sink, if there is one."""
        if self.sink is not None:
            try:
                self.sink.write(f'[launch] {message}\n')
                self.sink.flush()
            except ValueError:   # the sink was closed (a caller's log file at its exit)
                pass

    def spec(self, name: str) -> NodeSpec:
        """The launch file's entry of node ``name`` (or of the container, with --compose)."""
        if self._container is not None and name == self._container.name:
            return self._container
        return next(s for s in self.config.nodes if s.name == name)

    def composed(self) -> list[NodeSpec]:
        """The nodes that run in the container: with ``compose``, every node but those marked ``compose:
        false`` and those started by a command line or with arguments of their own."""
        if not self.compose:
            return []
        return [s for s in self.config.nodes if s.compose and not s.cmd and not s.arguments]

    def start(self) -> None:
        """Start every node of the launch file as its own process, or the composed ones in one container
        process (does not wait for them to come up)."""
        param_dir = Path(self._tmp.name)
        self.state_dir.mkdir(parents=True, exist_ok=True)
        for spec in self.config.nodes:
            env = dict(self.env)
            env.update(spec.env)
            self._commands[spec.name] = (node_command(spec, param_dir), env)
        inside = self.composed()
        specs = [s for s in self.config.nodes if s not in inside]
        if inside:
            self._container = self._container_spec(inside)
            specs.insert(0, self._container)
        for spec in specs:
            cmd, env = self._commands[spec.name]
            proc = ManagedProcess(spec.name, cmd, env=env, sink=self.sink).start()
            self.processes.append(proc)
            what = f'{spec.package}/{spec.executable}' if not spec.cmd else ' '.join(spec.cmd)
            if spec is self._container:
                what = 'component container: ' + ', '.join(s.name for s in inside)
            extra = f', respawn after {spec.respawn_delay:g} s, at most {_times(spec.respawn_max_retries)}' \
                if spec.respawn else ''
            self.log(f'started {spec.fqn} ({what}) pid {proc.pid}{extra}')
        if any(s.respawn for s in self.config.nodes):
            self.log(f'node state ({STATE_ENV}, kept across respawns): {self.state_dir}')

    def _container_spec(self, inside: list[NodeSpec]) -> NodeSpec:
        """The container process of the composed nodes: each node's own --ros-args, as node-local arguments.

        It is one process: when it dies every node in it dies, so it is never respawned, and it is
        required when one of its nodes is.
        """
        entries, env = [], dict(self.env)
        for spec in inside:
            cmd, node_env = self._commands[spec.name]
            entries.append({'name': spec.name, 'package': spec.package, 'executable': spec.executable,
                            'ros_args': cmd[cmd.index('--ros-args'):]})
            env.update(node_env)
        name = CONTAINER
        self._commands[name] = ([sys.executable, '-m', 'essg_bringup.container', json.dumps(entries)], env)
        return NodeSpec(package='essg_bringup', executable='container', name=name,
                        required=any(s.required for s in inside))

    def wait_until_up(self) -> None:
        """Block until every node appears in the ROS graph; raise if one dies or times out."""

        wanted = {spec.fqn for spec in self.config.nodes}
        context = rclpy.Context()
        domain = self.env.get('ROS_DOMAIN_ID')   # the nodes' domain, which need not be this process's
        # no arguments: this process's own command line (launch arguments) is not for rcl
        rclpy.init(args=['essg_launch'], context=context, domain_id=int(domain) if domain else None)
        try:
            probe = Node('essg_launch_probe', context=context, enable_rosout=False,
                         start_parameter_services=False)
            deadline = time.monotonic() + self.up_timeout
            while True:
                self._raise_if_dead()
                seen = {(ns.rstrip('/') + '/' + n) for n, ns in probe.get_node_names_and_namespaces()}
                missing = wanted - seen
                if not missing:
                    break
                if time.monotonic() > deadline:
                    raise LaunchError(f'nodes not up after {self.up_timeout:.0f} s: {sorted(missing)}')
                time.sleep(0.1)
            probe.destroy_node()
        finally:
            rclpy.shutdown(context=context)
        self.log(f'all {len(wanted)} nodes are up')

    def _raise_if_dead(self) -> None:
        """A node that dies before the graph is up ends the launch, respawn or not (it would fail again)."""
        for proc in self.processes:
            code = proc.poll()
            if code is not None:
                self._handled.add(proc.pid)
                self.deaths.append(Death(proc.name, proc.pid, code, 'shutdown'))
                self.exit_reason = f'{proc.name} {describe_exit(code)} before the graph was up'
                self.exit_code = shell_code(code) or 1
                self.log(f'shutting down: {self.exit_reason}')
                tail = '\n'.join(list(proc.lines)[-15:])
                raise LaunchError(f'{self.exit_reason}:\n{tail}', exit_code=self.exit_code)

    # supervision ---------------------------------------------------------------------------------
    def supervise(self) -> int | None:
        """Deal with every node that exited since the last call; return an exit status when the launch must end.

        Each death is logged and kept in :attr:`deaths`. A node with ``respawn`` that has respawns
        left is started again once its ``respawn_delay`` has passed (later calls do it); otherwise a
        required node ends the launch (the return value: its shell-style exit status, also in
        :attr:`exit_code`, the reason in :attr:`exit_reason`) and a non-required one stays stopped.
        """
        now = time.monotonic()
        for proc in list(self.processes):
            code = proc.poll()
            if code is None or proc.pid in self._handled or proc.name in self._due:
                continue
            self._handled.add(proc.pid)
            spec = self.spec(proc.name)
            used = self._respawns.get(proc.name, 0)
            left = spec.respawn_max_retries < 0 or used < spec.respawn_max_retries
            spent = f'; no respawn left ({used} used)' if spec.respawn and not left else ''
            if self._stopping or self.exit_code is not None:
                death = Death(proc.name, proc.pid, code, 'left stopped')
                self.log(f'{death.describe()}; the launch is ending')
            elif spec.respawn and left:
                self._due[proc.name] = now + spec.respawn_delay
                death = Death(proc.name, proc.pid, code, 'respawned', used + 1)
                self.log(f'{death.describe()}; respawning it in {spec.respawn_delay:g} s '
                         f'(respawn {used + 1} of {_times(spec.respawn_max_retries, "")})')
            elif spec.required:
                death = Death(proc.name, proc.pid, code, 'shutdown')
                self.log(f'{death.describe()}{spent}; it is required: the launch ends')
                self.exit_reason = f'{proc.name} {describe_exit(code)}'
                self.exit_code = shell_code(code)
            else:
                death = Death(proc.name, proc.pid, code, 'left stopped')
                self.log(f'{death.describe()}{spent}; not required: the launch goes on without it')
            self.deaths.append(death)
            if not death.respawned:
                tail = [line for line in list(proc.lines)[-5:] if line.strip()]
                if tail:
                    self.log(f'last lines of {proc.name}: ' + ' | '.join(tail))
        if self.exit_code is None and not self._stopping:
            for name, due in list(self._due.items()):
                if now >= due:
                    self._respawn(name)
        return self.exit_code

    def _respawn(self, name: str) -> None:
        del self._due[name]
        cmd, env = self._commands[name]
        self._respawns[name] = self._respawns.get(name, 0) + 1
        index = next(i for i, p in enumerate(self.processes) if p.name == name)
        spec = self.spec(name)
        try:
            proc = ManagedProcess(name, cmd, env=env, sink=self.sink).start()
        except ProcessError as exc:   # the executable vanished, no more processes, ...
            self.log(f'cannot respawn {spec.fqn}: {exc}' + ('; it is required: the launch ends' if spec.required
                                                           else '; it stays stopped'))
            death = next(d for d in reversed(self.deaths) if d.name == name)
            death.action = 'shutdown' if spec.required else 'left stopped'
            if spec.required:
                self.exit_reason, self.exit_code = f'{name} could not be respawned', 1
            return
        self.processes[index] = proc
        self.log(f'respawned {spec.fqn}: pid {proc.pid} (respawn {self._respawns[name]} of '
                 f'{_times(spec.respawn_max_retries, "")})')

    def _cancel_respawn(self, name: str) -> None:
        """Drop a pending respawn of ``name``; its death then reads 'left stopped'."""
        if self._due.pop(name, None) is not None:
            death = next(d for d in reversed(self.deaths) if d.name == name)
            death.action = 'left stopped'
            self.log(f'respawn of {name} cancelled: the launch is ending')

    def stop_nodes(self, names: list[str], timeout: float = 20.0) -> dict[str, int]:
        """Stop these nodes now, in an orderly way (SIGINT first): not deaths, so not respawned nor reported.

        ``essg demo`` stops the graph before the recorder with it. Returns the exit code per node.
        """
        procs = [p for p in self.processes if p.name in names]
        for proc in procs:
            self._cancel_respawn(proc.name)
            if proc.alive():
                self._handled.add(proc.pid)
        return stop_all(procs, timeout=timeout)

    def request_stop(self, *_: object) -> None:
        """Make :meth:`spin` return (the SIGINT / SIGTERM handler while it runs)."""
        self._stop_requested = True

    def spin(self, timeout: float | None = None) -> int:
        """Run until Ctrl-C/SIGTERM (0), ``timeout`` (0) or a required node's end; return the exit status.

        The status of a node's end is shell-style: its exit code, or 128 + N when signal N killed it.
        """
        old = {s: signal.signal(s, self.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        deadline = None if timeout is None else time.monotonic() + timeout
        code = 0
        try:
            while not self._stop_requested:
                ended = self.supervise()
                if ended is not None:
                    code = ended
                    break
                if deadline is not None and time.monotonic() > deadline:
                    self.exit_reason = 'timeout'
                    break
                time.sleep(0.1)
            else:
                self.exit_reason = 'stop requested (signal)'
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)
        self.log(f'shutting down: {self.exit_reason}')
        return code

    def shutdown(self, timeout: float = 20.0) -> dict[str, int]:
        """Stop every process (SIGINT, then SIGTERM / SIGKILL after ``timeout``); return the exit code per node.

        Deaths not yet reported are reported first (a node killed in the last instant is not
        silently stopped), and the deaths of the whole launch are summed up.
        """
        self._stopping = True
        if self.processes:
            self.supervise()
        for name in list(self._due):
            self._cancel_respawn(name)
        codes = stop_all(self.processes, timeout=timeout)
        if codes:
            self.log('stopped: ' + ', '.join(f'{n} ({_short(c)})' for n, c in codes.items()))
        if self.deaths:
            self.log(f'{len(self.deaths)} node death(s) during the launch: '
                     + '; '.join(f'{d.name} {describe_exit(d.code)} ({d.action})' for d in self.deaths))
        self.processes = []
        self._tmp.cleanup()
        return codes


def _times(n: int, unit: str = ' respawns') -> str:
    return ('unlimited' if n < 0 else str(n)) + unit


def _short(code: int) -> str:
    return str(code) if code >= 0 else f'signal {-code}'
