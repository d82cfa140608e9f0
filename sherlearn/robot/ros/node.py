"""The ROS 1 process plumbing: importing rospy, reaching the master, one node per process, and a
``roscore`` launcher for tests, benchmarks and the stand-in.

Addresses: a node binds one address, never every interface (:func:`node_address`): loopback
when the master is, the interface that routes to the master when it is elsewhere, or what
``ROS_IP`` / ``ROS_HOSTNAME`` name. Routing to the master rather than refusing: the master's
address already names the robots' network, and a hand-set ROS_IP alone would still leave rospy
listening on all interfaces.

rospy comes from Debian's packages through a ``.pth`` file (scripts/ros_setup.sh); nothing here
imports it at module import time, so ``import sherlearn`` never needs ROS.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import xmlrpc.client
from collections.abc import Mapping
from pathlib import Path
from types import ModuleType
from typing import Any
from urllib.parse import urlparse

from sherlearn.errors import ConfigError, MissingDependencyError, RobotConnectionError


def require_rospy() -> ModuleType:
    """Import rospy, or say how to install it."""
    try:
        import rospy  # type: ignore[import-not-found, unused-ignore]
    except ImportError as err:
        raise MissingDependencyError(
            "the ROS backend needs rospy (ROS 1): run `bash scripts/ros_setup.sh` (Debian: "
            "apt-get install ros-core python3-rospy python3-geometry-msgs python3-std-msgs "
            f"python3-sensor-msgs, then the .pth it writes); import failed: {err}"
        ) from err
    module: ModuleType = rospy
    return module


class _TimeoutTransport(xmlrpc.client.Transport):
    def __init__(self, timeout_s: float) -> None:
        super().__init__()
        self._timeout_s = timeout_s

    def make_connection(self, host: Any) -> Any:
        conn = super().make_connection(host)
        conn.timeout = self._timeout_s
        return conn


def master_pid(uri: str, timeout_s: float) -> int:
    """The master's pid via XML-RPC ``getPid``; raises OSError or TimeoutError after
    ``timeout_s`` (never hangs, unlike rospy's own retry loop)."""
    proxy = xmlrpc.client.ServerProxy(uri, transport=_TimeoutTransport(timeout_s))
    answer: Any = proxy.getPid("/sherlearn_probe")
    code, _msg, pid = answer
    if code != 1:
        raise OSError(f"master answered getPid with code {code!r}")
    return int(pid)


def check_master(uri: str, timeout_s: float) -> int:
    """Wait up to ``timeout_s`` for the master at ``uri``; RobotConnectionError if it never
    answers."""
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while True:
        left = deadline - time.monotonic()
        try:
            return master_pid(uri, max(0.05, min(0.5, left)))
        except (OSError, xmlrpc.client.Error) as err:
            last = err
        if time.monotonic() >= deadline:
            raise RobotConnectionError(
                f"no ROS master answered at {uri} within {timeout_s:.1f} s ({last}); start "
                "`roscore` there, or pass --master-uri / set ROS_MASTER_URI to the robots' master"
            )
        time.sleep(0.05)


def joined_master(rospy: ModuleType) -> str | None:
    """The master this process's node joined, asked of the node itself (its XML-RPC
    ``getMasterUri``): None before a node started, "" when the node no longer answers."""
    if not rospy.core.is_initialized():
        return None
    proxy = xmlrpc.client.ServerProxy(rospy.core.get_node_uri(), transport=_TimeoutTransport(0.5))
    try:
        answer: Any = proxy.getMasterUri("/sherlearn_probe")
    except (OSError, xmlrpc.client.Error):
        return ""
    code, _msg, uri = answer
    return str(uri) if code == 1 else ""


def ensure_node(name: str, master_uri: str, timeout_s: float = 5.0) -> ModuleType:
    """Start this process's ROS node once (checking the master first); rospy afterwards.
    rospy allows one node per process, and keeps it: nothing here remembers it besides."""
    rospy = require_rospy()
    joined = joined_master(rospy)
    if joined is not None:
        if joined and joined != master_uri:
            raise RobotConnectionError(
                f"this process's ROS node already talks to {joined}; one process "
                f"cannot also join {master_uri} (rospy allows one node per process)")
        if rospy.is_shutdown():
            raise RobotConnectionError("this process's ROS node has shut down; start a new "
                                       "process to reconnect")
        return rospy
    check_master(master_uri, timeout_s)
    addr = node_address(master_uri, os.environ)
    os.environ["ROS_MASTER_URI"] = master_uri
    if not os.environ.get("ROS_IP") and not os.environ.get("ROS_HOSTNAME"):
        os.environ["ROS_IP"] = addr  # what rospy advertises; it would bind every interface
    _bind_only(addr)
    rospy.init_node(name, anonymous=True, disable_signals=True, disable_rosout=True)
    return rospy


def exit_on_sigterm() -> None:
    """SIGTERM -> ``sys.exit(143)``, where nothing else handles it (main thread only): the
    SystemExit unwinds a control loop through its ``finally`` (zero velocity); the watchdog's
    command timeout zeroes the robots even if the unwinding stalls."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))


def _is_loopback(host: str) -> bool:
    return host.startswith("127.") or host in ("localhost", "::1")


def node_address(master_uri: str, environ: Mapping[str, str]) -> str:
    """The one IPv4 address this process's node listens on (rospy's servers bind only it).

    - ``ROS_IP`` or ``ROS_HOSTNAME`` named: that address (a host name resolved);
    - nothing named and a loopback master: 127.0.0.1;
    - nothing named and a master elsewhere: the address of the interface that routes to the
      master (the one the master and the robots reach us on; found with a UDP ``connect``,
      which sends nothing). rospy alone would bind every interface (0.0.0.0) here.

    Raises:
        ConfigError: ROS_IPV6 on, a name that does not resolve, or a loopback address named
            with a master on another machine (it could not reach us), in one line each.
    """
    if environ.get("ROS_IPV6", "").lower() == "on":
        raise ConfigError("ROS_IPV6=on is not supported by sherlearn's ROS nodes; unset it")
    host = urlparse(master_uri).hostname or ""
    named = environ.get("ROS_IP") or environ.get("ROS_HOSTNAME") or ""
    if named:
        what = "ROS_IP" if environ.get("ROS_IP") else "ROS_HOSTNAME"
        try:
            addr = socket.gethostbyname(named)
        except OSError:
            raise ConfigError(f"{what}={named} does not resolve to an address of this "
                              "machine; set ROS_IP to one") from None
        if _is_loopback(addr) and not _is_loopback(host):
            raise ConfigError(f"{what}={named} is loopback but the ROS master {master_uri} is "
                              "on another machine, which could not reach this node; set ROS_IP "
                              "to this machine's address on the robots' network")
        return addr
    if _is_loopback(host):
        return "127.0.0.1"
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect((host, urlparse(master_uri).port or 11311))
            return str(s.getsockname()[0])
    except OSError as err:
        raise ConfigError(f"no route from this machine to the ROS master {master_uri} ({err}); "
                          "set ROS_IP to this machine's address on the robots' network") from None


def _bind_only(addr: str) -> None:
    """Make rospy's XML-RPC and TCPROS servers bind ``addr`` alone (rospy binds 0.0.0.0 for any
    non-loopback ROS_IP). Both look ``rosgraph.network.get_bind_address`` up at call time."""
    import rosgraph.network  # type: ignore[import-not-found, unused-ignore]

    rosgraph.network.get_bind_address = lambda address=None: addr


def system_publishers(uri: str, topics: list[str], timeout_s: float = 0.5) -> dict[str, list[str]]:
    """Topic -> the nodes the master lists as its publishers (XML-RPC ``getSystemState``)."""
    proxy = xmlrpc.client.ServerProxy(uri, transport=_TimeoutTransport(timeout_s))
    answer: Any = proxy.getSystemState("/sherlearn_probe")
    code, _msg, state = answer
    if code != 1:
        raise OSError(f"master answered getSystemState with code {code!r}")
    return {topic: list(nodes) for topic, nodes in state[0] if topic in topics}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class RosCore:
    """A ``roscore`` on a free loopback port, with ROS_HOME in a temporary folder.

    ``with RosCore() as core: core.uri`` ... ``core.kill()`` ends it at once (tests of a dying
    master). ``env`` is the environment for child processes that should join it.
    """

    def __init__(self, port: int | None = None, startup_timeout_s: float = 20.0) -> None:
        self.port = port or free_port()
        self.uri = f"http://127.0.0.1:{self.port}"
        self.startup_timeout_s = startup_timeout_s
        self._home = tempfile.mkdtemp(prefix="sherlearn-roshome-")
        self.env = {**os.environ, "ROS_MASTER_URI": self.uri, "ROS_IP": "127.0.0.1",
                    "ROS_HOME": self._home}
        self.env.pop("ROS_HOSTNAME", None)
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> RosCore:
        exe = shutil.which("roscore")
        if exe is None:
            raise MissingDependencyError("roscore not found: run `bash scripts/ros_setup.sh`")
        log = open(Path(self._home) / "roscore.log", "wb")  # noqa: SIM115 - closed in kill()
        self.proc = subprocess.Popen([exe, "-p", str(self.port)], env=self.env, stdout=log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        self._log = log
        check_master(self.uri, self.startup_timeout_s)
        return self

    def kill(self, sig: int = signal.SIGKILL) -> None:
        """End roscore and what it started. roslaunch puts rosmaster and rosout in sessions of
        their own, so they are found by parent pid and signalled one by one."""
        if self.proc is not None and self.proc.poll() is None:
            kids = _descendants(self.proc.pid)
            for pid in ([self.proc.pid, *kids] if sig == signal.SIGKILL else [self.proc.pid]):
                _signal(pid, sig)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                _signal(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)
            for pid in kids:  # whatever a graceful stop left behind
                _signal(pid, signal.SIGKILL)
        if getattr(self, "_log", None) is not None:
            self._log.close()

    def __enter__(self) -> RosCore:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.kill(signal.SIGINT)
        shutil.rmtree(self._home, ignore_errors=True)


def _signal(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _descendants(pid: int) -> list[int]:
    """Child processes of ``pid``, recursively (Linux /proc)."""
    parents: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        parents.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out
