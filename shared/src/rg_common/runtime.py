"""Service runtime shared by every service.

A :class:`ServiceNode` owns one Zenoh session and everything declared on it: the liveliness
token ``rg/<hand>/alive/<service>`` (declared by ``announce()`` once the service is ready),
subscribers, queryables and publishers. Leaving its ``with`` block undeclares the token, joins
the workers, undeclares everything else (newest first) and closes the session: a Zenoh
process with a callback still declared never exits.

:func:`run_service` is the common ``__main__``: it configures logging once, turns SIGINT and
SIGTERM into a normal stop, opens the node and runs the service's setup and loop.
"""

from __future__ import annotations

import argparse
import logging
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import TypeVar

import zenoh

from . import codec, keys, trust
from .errors import MessageError
from .latest import Latest
from .messages import ErrorReply, LogEvent, Message
from .zconfig import add_zenoh_args, config_from_args

log = logging.getLogger("rg")
M = TypeVar("M", bound=Message)

_LOGGING_CONFIGURED = False
DECODE_WARN_INTERVAL_S = 5.0
"""At most one 'bad payload' log line per key per interval (a flood must not flood logs)."""
QUERY_POLL_S = 0.1


def configure_logging(service: str, level: str = "INFO") -> None:
    """Configure the root logger once per process (later calls only change the level)."""
    global _LOGGING_CONFIGURED
    root = logging.getLogger()
    root.setLevel(level.upper())
    if _LOGGING_CONFIGURED:
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"%(asctime)s %(levelname)s [{service}] %(name)s: %(message)s"))
    root.addHandler(handler)
    zenoh.init_log_from_env_or("error")
    _LOGGING_CONFIGURED = True


class _RateLimitedWarning:
    def __init__(self, interval_s: float = DECODE_WARN_INTERVAL_S):
        self.interval_s = interval_s
        self._last: dict[str, float] = {}
        self.suppressed = 0

    def __call__(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last.get(key, -1e9) >= self.interval_s:
            self._last[key] = now
            extra = f" (+{self.suppressed} suppressed)" if self.suppressed else ""
            self.suppressed = 0
            log.warning("%s: %s%s", key, text, extra)
        else:
            self.suppressed += 1


class TypedPublisher:
    """A Zenoh publisher that encodes typed messages (tagged with the stack key when the node
    has one: :mod:`rg_common.trust`)."""

    def __init__(self, pub: zenoh.Publisher, key_expr: str = "", service: str = "", stack_key: bytes | None = None):
        self._pub = pub
        self._key_expr = key_expr
        self._service = service
        self._stack_key = stack_key

    def put(self, msg: Message) -> None:
        data = codec.encode(msg)
        if self._stack_key is None:
            self._pub.put(data, encoding=codec.MSGPACK_ENCODING)
        else:
            self._pub.put(data, encoding=codec.MSGPACK_ENCODING,
                          attachment=trust.sign(self._stack_key, self._service, self._key_expr, data))


class ServiceNode:
    """One service's Zenoh presence; use as a context manager."""

    def __init__(self, service: str, hand: str, config: zenoh.Config, announce_on_enter: bool = True,
                 stack_key: bytes | None | bool = True):
        self.service = service
        self.stack_key: bytes | None = trust.load_key() if stack_key is True else (stack_key or None)
        """Tags every put and checks ``subscribe(..., trusted=...)`` (``rg_common.trust``);
        default: ``$RG_STACK_KEY`` / ``$RG_STACK_KEY_FILE``, None when unset."""
        self.untrusted = 0
        """Samples dropped because their tag was missing, wrong, or named an untrusted service."""
        self.announce_on_enter = announce_on_enter
        self.hand = hand
        self.config = config
        self.stop_event = threading.Event()
        self.session: zenoh.Session | None = None
        self._declared: list = []
        self._threads: list[threading.Thread] = []
        self._token = None
        self._warn = _RateLimitedWarning()
        self.decode_errors = 0
        self._log_pub: TypedPublisher | None = None
        self.clock: Callable[[], float] = time.time
        """Stamps of the node's own events (LogEvent): a service that holds the hand's state sets
        it to the stack's clock (``rg_common.clock.hand_time``)."""

    # -------------------------------------------------------------- lifecycle
    def __enter__(self) -> "ServiceNode":
        self.session = zenoh.open(self.config)
        if self.announce_on_enter:
            self.announce()
        return self

    def announce(self) -> None:
        """Declare the liveliness token ``rg/<hand>/alive/<service>`` (once): call it when
        every subscriber and queryable is declared, so that 'alive' means 'ready'."""
        if self._token is None and self.session is not None and not self.stopping:
            self._token = self.session.liveliness().declare_token(keys.alive(self.service, self.hand))
            log.info("%s ready as %s", self.service, keys.alive(self.service, self.hand))

    def withdraw(self) -> None:
        """Undeclare the liveliness token (the service is up but unusable); ``announce`` again later."""
        if self._token is not None:
            try:
                self._token.undeclare()
            except Exception:
                pass
            self._token = None
            log.info("%s withdrew %s", self.service, keys.alive(self.service, self.hand))

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Leave: the token first (peers see the service go at once), then the workers, then
        every declared entity (newest first), then the session."""
        self.stop_event.set()
        if self._token is not None:
            try:
                self._token.undeclare()
            except Exception:  # already gone with the session
                pass
            self._token = None
        for t in self._threads:
            t.join(timeout=1.0)
        for ent in reversed(self._declared):
            try:
                ent.undeclare()
            except Exception:
                pass
        self._declared.clear()
        if self.session is not None:
            self.session.close()
            self.session = None
        log.info("%s stopped", self.service)

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until stop is requested (True) or the timeout passes (False)."""
        return self.stop_event.wait(timeout_s)

    @property
    def stopping(self) -> bool:
        return self.stop_event.is_set()

    # -------------------------------------------------------------- declarations
    def _keep(self, ent):
        self._declared.append(ent)
        return ent

    def publisher(self, key: str, express: bool = False) -> TypedPublisher:
        assert self.session is not None
        return TypedPublisher(self._keep(self.session.declare_publisher(key, express=express)), key, self.service,
                              self.stack_key)

    def subscribe(self, key: str, cls: type[M], on_message: Callable[[M, str], None],
                  trusted: frozenset[str] | None = None) -> None:
        """Decode each sample as ``cls`` and hand it to ``on_message(msg, key)``.

        A payload that fails to decode is counted and logged (rate-limited), never raised
        into Zenoh's receive thread. ``on_message`` must be quick. ``trusted``: when the node
        has a stack key, only samples tagged by one of these services are accepted (others
        are counted in ``untrusted`` and logged, rate-limited); without a key all are.
        """
        assert self.session is not None
        check = self.stack_key if trusted is not None else None

        def cb(sample: zenoh.Sample) -> None:
            k = str(sample.key_expr)
            if sample.kind != zenoh.SampleKind.PUT:
                return
            payload = sample.payload.to_bytes()
            if check is not None:
                att = sample.attachment
                who = trust.verify(check, att.to_bytes() if att is not None else None, k, payload)
                if who is None or who not in trusted:
                    self.untrusted += 1
                    self._warn(k + "#trust", f"ignored a {cls.KIND} " + (f"from untrusted service {who!r}" if who else
                                                                         "without a valid stack-key tag"))
                    return
            try:
                msg = codec.decode(cls, payload)
            except MessageError as e:
                self.decode_errors += 1
                self._warn(k, f"rejected {cls.KIND}: {e}")
                return
            try:
                on_message(msg, k)
            except Exception:
                log.exception("handler for %s failed", k)

        self._keep(self.session.declare_subscriber(key, cb))

    def subscribe_latest(self, key: str, cls: type[M], latest: Latest[M] | None = None,
                         trusted: frozenset[str] | None = None) -> Latest[M]:
        """Keep only the newest valid message of ``key`` (``trusted``: see :meth:`subscribe`)."""
        holder: Latest[M] = latest if latest is not None else Latest()
        self.subscribe(key, cls, lambda msg, _k: holder.put(msg), trusted)
        return holder

    def serve(self, key: str, request_cls: type[M], handler: Callable[[M], Message], workers: int = 1) -> None:
        """Answer queries on ``key``: decode ``request_cls``, call ``handler`` on a worker thread.

        Queries are queued (never dropped) and served by ``workers`` threads in arrival order.
        A :class:`MessageError` from decoding or from the handler becomes ``reply_err`` with
        ``{"error", "detail"}``; any other exception becomes ``internal_error``. The reply is
        JSON when the request was JSON-encoded or asks ``?fmt=json``.
        """
        assert self.session is not None
        q: queue.Queue = queue.Queue()
        self._keep(self.session.declare_queryable(key, q.put))
        for i in range(workers):
            t = threading.Thread(target=self._query_worker, args=(key, q, request_cls, handler), name=f"{self.service}-q{i}", daemon=True)
            t.start()
            self._threads.append(t)

    def _query_worker(self, key, q: queue.Queue, request_cls, handler) -> None:
        while not self.stop_event.is_set():
            try:
                query = q.get(timeout=QUERY_POLL_S)
            except queue.Empty:
                continue
            with query:
                answer_query(query, key, request_cls, handler)

    def watch_liveliness(self, key: str, on_change: Callable[[str, bool], None]) -> None:
        """Call ``on_change(token_key, alive)`` for every token under ``key`` (history included)."""
        assert self.session is not None

        def cb(sample: zenoh.Sample) -> None:
            try:
                on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
            except Exception:
                log.exception("liveliness handler for %s failed", key)

        self._keep(self.session.liveliness().declare_subscriber(key, cb, history=True))

    def log_event(self, level: str, text: str) -> None:
        """Log locally and publish a LogEvent on ``event/<service>/log`` for the recorder."""
        getattr(log, level)(text)
        if self.session is None:
            return
        if self._log_pub is None:
            self._log_pub = self.publisher(keys.event_log(self.service, self.hand))
        self._log_pub.put(LogEvent(self.clock(), level, text))

    def spawn(self, target: Callable[[], None], name: str) -> threading.Thread:
        """Run ``target`` on a daemon thread joined at close (it should watch ``stopping``)."""
        t = threading.Thread(target=target, name=f"{self.service}-{name}", daemon=True)
        t.start()
        self._threads.append(t)
        return t


def wants_json(query: zenoh.Query, payload: bytes | None) -> bool:
    if query.parameters.get("fmt") == "json":
        return True
    enc = query.encoding
    if enc is not None and str(enc).startswith(codec.JSON_ENCODING):
        return True
    return bool(payload) and codec.is_json(payload)


_REJECT_WARN = _RateLimitedWarning()


def answer_query(query: zenoh.Query, key: str, request_cls: type[M], handler: Callable[[M], Message]) -> None:
    """Decode, handle and reply to one query; never raises. Rejections are logged rate-limited."""
    payload = query.payload.to_bytes() if query.payload is not None else b""
    as_json = wants_json(query, payload)
    try:
        request = codec.decode(request_cls, payload)
        reply = handler(request)
        data, enc = codec.encode_as(reply, as_json)
        query.reply(key, data, encoding=enc)
        return
    except MessageError as e:
        err = ErrorReply.of(e)
        _REJECT_WARN(key, f"rejected request: {e}")
    except Exception as e:  # the service survives any handler bug
        log.exception("%s: handler failed", key)
        err = ErrorReply("internal_error", f"{type(e).__name__}: {e}")
    data, enc = codec.encode_as(err, as_json)
    try:
        query.reply_err(data, encoding=enc)
    except Exception:
        log.exception("%s: could not send the error reply", key)


# ------------------------------------------------------------------ process entry
def install_stop_signals(stop_event: threading.Event) -> None:
    """SIGINT and SIGTERM set ``stop_event`` (the main loop then leaves normally)."""

    def handler(signum, _frame):
        log.info("received %s, stopping", signal.Signals(signum).name)
        stop_event.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def service_arg_parser(service: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"rg-{service.replace('_', '-')}", description=description)
    p.add_argument("--hand", default=keys.DEFAULT_HAND, help="hand id: keys are rg/<hand>/... (default: %(default)s)")
    p.add_argument("--log-level", default="INFO", help="logging level (default: %(default)s)")
    add_zenoh_args(p)
    return p


def run_service(service: str, args: argparse.Namespace, body: Callable[[ServiceNode], None]) -> int:
    """Common main: logging, signals, node lifecycle. ``body(node)`` declares and runs.

    ``body`` either declares what it needs and returns (the runtime then announces the
    liveliness token and waits for the stop signal), or runs its own loop until
    ``node.stopping``, calling ``node.announce()`` once it is ready. The node is closed
    afterwards in any case. Returns the process exit code.
    """
    configure_logging(service, args.log_level)
    stop = threading.Event()
    install_stop_signals(stop)
    try:
        node = ServiceNode(service, args.hand, config_from_args(args), announce_on_enter=False)
        node.stop_event = stop
        with node:
            body(node)
            node.announce()
            node.wait()
    except zenoh.ZError as e:
        log.error("zenoh: %s", e)
        return 2
    except trust.StackKeyError as e:
        log.error("stack key: %s", e)
        return 2
    except KeyboardInterrupt:
        pass
    return 0
