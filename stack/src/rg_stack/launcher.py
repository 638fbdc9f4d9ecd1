"""Start the local stack as separate processes, watch their liveliness, stop them cleanly.

Every child starts through ``rg_stack.deathsig`` (``prctl(PR_SET_PDEATHSIG)``), from one
spawner thread that lives as long as the launcher: when ``rg up`` dies, even by SIGKILL, the
kernel signals its children (SIGKILL; the recorder gets SIGTERM so that it can finish its file).

Each run gives its children a fresh stack key (``$RG_STACK_KEY_FILE``, mode 0600, removed at
stop) unless the environment already names one: the services tag their puts with it and the
controller trusts only tagged poses (``rg_common.trust``).

Policy: nothing is restarted. When any process exits on its own, the launcher says which one
and with what code, stops all the others and exits non-zero (like honcho). SIGINT/SIGTERM
stop every process: the services together first, then the recorder, the router last (each
group: SIGTERM, then SIGKILL after a grace period).
"""

from __future__ import annotations

import errno
import logging
import os
import queue
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import zenoh

from rg_common import keys, trust
from rg_common.errors import MessageError
from rg_common.messages import SwapReply, SwapRequest
from rg_common.runtime import answer_query
from rg_common.zconfig import make_config

log = logging.getLogger("rg.up")

ROUTER = "router"
RECORDER = "recorder"
STOP_GRACE_S = 2.5
"""SIGTERM -> SIGKILL delay per process group (services must stop within 2 s)."""
POLL_S = 0.05


@dataclass(frozen=True)
class ProcessSpec:
    name: str
    """Service name; also the liveliness name ``rg/<hand>/alive/<name>`` (router: none)."""
    argv: tuple[str, ...]
    has_token: bool = True
    death_signal: int = signal.SIGKILL
    """Sent by the kernel to the child when the launcher dies (``rg_stack.deathsig``)."""


SERVICE_MODULES = {
    "sim": "rg_sim",
    "hand_emulator": "rg_sim.emulator",
    "hand_io": "rg_hand_io",
    "tracker": "rg_tracker",
    "controller": "rg_controller",
    "planner": "rg_planner",
    RECORDER: "rg_recorder",
}
BACKEND_SERVICES = {
    "sim": ("sim", "controller", "planner"),
    "emulated": ("hand_emulator", "hand_io", "controller", "planner"),
    "hardware": ("hand_io", "tracker", "controller", "planner"),
}
BACKEND_PROCESSES = {
    "sim": ("sim",),
    "emulated": ("hand_emulator", "hand_io"),
    "hardware": ("hand_io", "tracker"),
}
"""What ``rg swap`` stops and starts; everything else (controller, planner, recorder) stays."""
EMULATED_HAND_IO_ARGS = ("--latency-timer-ms", "4", "--teensy-timeout-ms", "10", "--fault-after-s", "1.0",
                         "--start-timeout-s", "60")
"""Reply timeouts of the emulated hand (the SDK waits 2 x latency + 2 ms): the emulator is a
Python process sharing the CPUs with the whole stack, so it answers later than a servo behind a
USB adapter with a 1 ms timer; a real hand keeps the config's values."""


@dataclass(frozen=True)
class HardwarePorts:
    dynamixel_port: str | None = None
    teensy_port: str | None = None
    hw_config: str | None = None


def backend_args(backend: str, run_dir: str, ports: HardwarePorts = HardwarePorts()) -> dict[str, list[str]]:
    """Extra command-line arguments of the backend's processes (pure)."""
    if backend == "emulated":
        dxl, teensy = os.path.join(run_dir, "dynamixel"), os.path.join(run_dir, "teensy")
        cfg = ["--hw-config", ports.hw_config] if ports.hw_config else []
        return {"hand_emulator": ["--dynamixel-link", dxl, "--teensy-link", teensy, *cfg],
                "hand_io": ["--dynamixel-port", dxl, "--teensy-port", teensy, *EMULATED_HAND_IO_ARGS, *cfg]}
    if backend == "hardware":
        a = []
        if ports.dynamixel_port:
            a += ["--dynamixel-port", ports.dynamixel_port]
        if ports.teensy_port:
            a += ["--teensy-port", ports.teensy_port]
        if ports.hw_config:
            a += ["--hw-config", ports.hw_config]
        return {"hand_io": a}
    return {}


TRACKING_MODES = ("truth", "tags-imu")
"""``truth``: the sim publishes the true object pose; ``tags-imu``: it publishes camera images and
IMU samples instead and the tracker fuses them into ``state/object_pose``."""
TRACKING_ARGS = {"sim": ("--tracking", "tags-imu"), "tracker": ("--source", "tags-imu")}
TRACKED_POSE_ARGS = {"controller": ("--reach-margin", "0.1")}
"""Where the tracker makes the pose (noisy, late), the controller stops inside the tolerance."""


@dataclass
class StackPlan:
    hand: str
    endpoint: str
    processes: list[ProcessSpec] = field(default_factory=list)
    backend: str = "sim"

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.processes]


def plan_stack(
    hand: str = keys.DEFAULT_HAND,
    backend: str = "sim",
    only: Sequence[str] | None = None,
    record: str | None = None,
    endpoint: str = "tcp/127.0.0.1:7447",
    extra_args: dict[str, Sequence[str]] | None = None,
    python: str = sys.executable,
    view: str | None = None,
    tracking: str = "truth",
) -> StackPlan:
    """Which processes ``rg up`` starts, with their command lines (pure). ``view``: also watch
    live, ``"native"`` (a spawned Rerun viewer) or ``"web"`` (the web viewer, for no display)."""
    if backend not in BACKEND_SERVICES:
        raise ValueError(f"unknown backend {backend!r}; use one of {sorted(BACKEND_SERVICES)}")
    if tracking not in TRACKING_MODES:
        raise ValueError(f"unknown tracking {tracking!r}; use one of {TRACKING_MODES}")
    if only:
        unknown = [n for n in only if n not in SERVICE_MODULES]
        if unknown:
            raise ValueError(f"unknown service(s) {unknown}; known: {sorted(SERVICE_MODULES)}")
        services = list(dict.fromkeys(only))
    else:
        services = list(BACKEND_SERVICES[backend])
        if tracking == "tags-imu" and "tracker" not in services:
            services.insert(1, "tracker")
        if record is not None or view is not None:
            services.append(RECORDER)
    extra_args = extra_args or {}
    plan = StackPlan(hand, endpoint)
    router_argv = (python, "-m", "rg_stack.router", "--listen", endpoint, *extra_args.get(ROUTER, ()))
    plan.processes.append(ProcessSpec(ROUTER, router_argv, has_token=False))
    # recorder first so that it sees the others arrive
    for name in sorted(services, key=lambda n: n != RECORDER):
        argv = [python, "-m", SERVICE_MODULES[name], "--hand", hand, "--connect", endpoint]
        if name == RECORDER:
            argv += ["--out", record if record is not None else ""]
            if view is not None:  # "native": a spawned viewer; "web": the web viewer served on loopback
                argv += ["--spawn"] if view == "native" else ["--serve-web"]
        if tracking == "tags-imu":
            argv += list(TRACKING_ARGS.get(name, ()))
        if "tracker" in services:
            argv += list(TRACKED_POSE_ARGS.get(name, ()))
        argv += list(extra_args.get(name, ()))
        plan.processes.append(ProcessSpec(name, tuple(argv), death_signal=signal.SIGTERM if name == RECORDER else signal.SIGKILL))
    plan.backend = backend
    return plan


def service_spec(name: str, hand: str, endpoint: str, extra: Sequence[str] = (), python: str = sys.executable) -> ProcessSpec:
    return ProcessSpec(name, (python, "-m", SERVICE_MODULES[name], "--hand", hand, "--connect", endpoint, *extra))


def endpoint_taken(endpoint: str) -> str | None:
    """Why the router cannot listen on ``endpoint`` (``tcp/HOST:PORT`` or ``tls/HOST:PORT``), or
    None when it can: a bind with SO_REUSEADDR fails only while another socket listens there."""
    proto, _, addr = endpoint.partition("/")
    host, _, port = addr.rpartition(":")
    if proto not in ("tcp", "tls") or not port.isdigit():
        return None  # not ours to check (udp, unix sockets...): zenoh reports its own errors
    host = host.strip("[]") or "0.0.0.0"
    try:
        infos = socket.getaddrinfo(host, int(port), type=socket.SOCK_STREAM)
    except socket.gaierror as e:
        return f"cannot resolve {host!r}: {e.strerror}"
    for family, kind, protocol, _, sockaddr in infos:
        with socket.socket(family, kind, protocol) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                sock.bind(sockaddr)
            except OSError as e:
                if e.errno == errno.EADDRINUSE:
                    return (f"port {port} on {sockaddr[0]} is already in use (another 'rg up', zenohd or rg-router?); "
                            f"stop it, or choose another endpoint with --listen")
                return f"cannot listen on {sockaddr[0]}:{port}: {e.strerror}"
    return None


class _Spawner:
    """Starts every child from one thread that lives as long as the process: the kernel's
    parent-death signal fires when the *thread* that forked a child ends, so a child started
    from a short-lived thread (a swap's worker) would die with that thread."""

    def __init__(self) -> None:
        self._q: queue.Queue = queue.Queue()
        threading.Thread(target=self._run, name="rg-up-spawner", daemon=True).start()

    def _run(self) -> None:
        while True:
            argv, kw, box, done = self._q.get()
            try:
                box.append(subprocess.Popen(argv, **kw))
            except BaseException as e:  # handed back to the caller
                box.append(e)
            done.set()

    def popen(self, spec: ProcessSpec, **kw) -> subprocess.Popen:
        argv = (sys.executable, "-m", "rg_stack.deathsig", str(int(spec.death_signal)), str(os.getpid()), "--", *spec.argv)
        box: list = []
        done = threading.Event()
        self._q.put((argv, kw, box, done))
        done.wait()
        if isinstance(box[0], BaseException):
            raise box[0]
        return box[0]


_SPAWNER: _Spawner | None = None
_SPAWNER_LOCK = threading.Lock()


def spawner() -> _Spawner:
    global _SPAWNER
    with _SPAWNER_LOCK:
        if _SPAWNER is None:
            _SPAWNER = _Spawner()
        return _SPAWNER


class Stack:
    """Runs a :class:`StackPlan`; ``with Stack(plan) as s: s.wait_alive(); s.supervise()``."""

    def __init__(self, plan: StackPlan, echo: Callable[[str], None] = print, env: dict | None = None):
        self.plan = plan
        self.echo = echo
        self.env = env
        self.procs: dict[str, subprocess.Popen] = {}
        self.alive: set[str] = set()
        self._alive_lock = threading.Lock()
        self._session: zenoh.Session | None = None
        self._sub = None
        self._swap_q = None
        self.stop_event = threading.Event()
        self.procs_lock = threading.RLock()
        self.swap_backend_args: Callable[[str], dict[str, list[str]]] = lambda _b: {}
        """backend -> extra arguments of its processes (set by ``rg up``)."""
        self._key_dir: str | None = None
        self.watcher_cfg: list[str] = []
        """Extra ``KEY:JSON5`` entries of the launcher's own session (``rg up --secure``: its certificate)."""

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> "Stack":
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _spawn(self, spec: ProcessSpec) -> None:
        # own process group: a Ctrl-C in the terminal reaches the launcher only, which then
        # stops the children in order
        with self.procs_lock:
            self.procs[spec.name] = spawner().popen(spec, env=self.env, start_new_session=True)
        self.echo(f"started {spec.name} (pid {self.procs[spec.name].pid})")

    # ------------------------------------------------------------------ swap
    def serve_swap(self) -> None:
        """Answer ``srv/stack/swap`` (SwapRequest -> SwapReply) from a worker thread."""
        assert self._session is not None
        q: queue.Queue = queue.Queue()
        self._swap_q = self._session.declare_queryable(keys.srv_stack_swap(self.plan.hand), q.put)
        key = keys.srv_stack_swap(self.plan.hand)

        def worker() -> None:
            while not self.stop_event.is_set():
                try:
                    query = q.get(timeout=0.1)
                except queue.Empty:
                    continue
                with query:
                    answer_query(query, key, SwapRequest, self.swap)

        threading.Thread(target=worker, name="rg-up-swap", daemon=True).start()

    def swap(self, req: SwapRequest) -> SwapReply:
        """Stop the running backend's processes, start ``req.to``'s, wait for their tokens."""
        if self.stop_event.is_set():
            raise MessageError("the stack is stopping", "unavailable")
        old = self.plan.backend
        with self.procs_lock:
            stopping = [(n, self.procs.pop(n)) for n in BACKEND_PROCESSES.get(old, ()) if n in self.procs]
            self.plan.processes = [p for p in self.plan.processes if p.name not in dict(stopping)]
        self.echo(f"swap {old} -> {req.to}: stopping {', '.join(n for n, _ in stopping) or 'nothing'}")
        stop_processes(stopping, self.echo)
        extra = self.swap_backend_args(req.to)
        specs = [service_spec(n, self.plan.hand, self.plan.endpoint, extra.get(n, ())) for n in BACKEND_PROCESSES[req.to]]
        with self.procs_lock:
            for spec in specs:
                self._spawn(spec)
                self.plan.processes.append(spec)
            self.plan.backend = req.to
            kept = tuple((n, p.pid) for n, p in self.procs.items() if n not in {s.name for s in specs})
        want = {s.name for s in specs}
        deadline = time.monotonic() + req.timeout_s
        while time.monotonic() < deadline and not self.stop_event.is_set():
            with self._alive_lock:
                if want <= self.alive:
                    break
            time.sleep(POLL_S)
        with self._alive_lock:
            missing = sorted(want - self.alive)
        ok = not missing
        detail = "" if ok else f"not alive after {req.timeout_s:.0f} s: {', '.join(missing)}"
        self.echo(f"swap {old} -> {req.to}: " + ("done" if ok else detail))
        return SwapReply(ok, req.to, detail, tuple(n for n, _ in stopping), tuple(sorted(want)), kept)

    def _ensure_stack_key(self) -> None:
        """Give the children a fresh stack key (``rg_common.trust``) unless the environment has one."""
        env = dict(os.environ if self.env is None else self.env)
        if not (env.get(trust.ENV_KEY) or env.get(trust.ENV_KEY_FILE)):
            self._key_dir = tempfile.mkdtemp(prefix="rg-key-")
            path = os.path.join(self._key_dir, "stack.key")
            trust.write_key_file(path, trust.new_key())
            env[trust.ENV_KEY_FILE] = path
        self.env = env

    def start(self) -> None:
        self._ensure_stack_key()
        router, *rest = self.plan.processes
        self._spawn(router)
        self._session = self._open_watcher()
        self._sub = self._session.liveliness().declare_subscriber(keys.alive_all(self.plan.hand), self._on_alive, history=True)
        for spec in rest:
            self._spawn(spec)

    def _open_watcher(self) -> zenoh.Session:
        deadline = time.monotonic() + 10.0
        while True:
            self._check_exits()
            try:
                return zenoh.open(make_config(connect=[self.plan.endpoint], extra=self.watcher_cfg))
            except zenoh.ZError:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"router at {self.plan.endpoint} did not come up") from None
                time.sleep(0.2)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        name = keys.service_of_alive_key(str(sample.key_expr))
        with self._alive_lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(name)
                self.echo(f"alive: {name}")
            else:
                self.alive.discard(name)
                self.echo(f"gone: {name}")

    def expected_tokens(self) -> set[str]:
        with self.procs_lock:
            return {p.name for p in self.plan.processes if p.has_token}

    def wait_alive(self, timeout_s: float = 60.0) -> bool:
        """Wait for every started service's liveliness token; False on timeout."""
        deadline = time.monotonic() + timeout_s
        want = self.expected_tokens()
        while time.monotonic() < deadline and not self.stop_event.is_set():
            self._check_exits()
            with self._alive_lock:
                if want <= self.alive:
                    return True
            time.sleep(POLL_S)
        with self._alive_lock:
            missing = sorted(want - self.alive)
        if missing:
            self.echo(f"not alive after {timeout_s:.0f} s: {', '.join(missing)}")
        return not missing

    def _check_exits(self) -> None:
        with self.procs_lock:
            for name, proc in self.procs.items():
                code = proc.poll()
                if code is not None:
                    raise ProcessExited(name, code)

    def supervise(self) -> None:
        """Block until stop is requested; raise ProcessExited when a child ends on its own."""
        while not self.stop_event.wait(POLL_S):
            self._check_exits()

    def stop(self) -> None:
        self.stop_event.set()
        if self._swap_q is not None:
            self._swap_q.undeclare()
            self._swap_q = None
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
        if self._session is not None:
            self._session.close()
            self._session = None
        # services (together) first, then the recorder (it records their goodbyes), the router last
        with self.procs_lock:
            names = list(self.procs)
        for group in ([n for n in names if n not in (ROUTER, RECORDER)], [RECORDER], [ROUTER]):
            stop_processes([(n, self.procs[n]) for n in group if n in self.procs], self.echo)
        self.procs.clear()
        if self._key_dir is not None:
            shutil.rmtree(self._key_dir, ignore_errors=True)
            self._key_dir = None


class ProcessExited(RuntimeError):
    def __init__(self, name: str, code: int):
        super().__init__(f"{name} exited with code {code}; stopping the stack (nothing is restarted)")
        self.name = name
        self.code = code


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def stop_processes(procs: list[tuple[str, subprocess.Popen]], echo: Callable[[str], None], grace_s: float = STOP_GRACE_S) -> None:
    """SIGTERM every process group at once, SIGKILL what is left after ``grace_s``."""
    for _, proc in procs:
        if proc.poll() is None:
            _signal_group(proc, signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for name, proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            echo(f"{name} ignored SIGTERM for {grace_s} s: killing it")
            _signal_group(proc, signal.SIGKILL)
            proc.wait()
        _signal_group(proc, signal.SIGKILL)  # reap anything the leader left in its group
        echo(f"stopped {name} (code {proc.returncode})")
