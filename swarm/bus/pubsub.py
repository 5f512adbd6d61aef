"""How a process hears and speaks on the bus: the :class:`Inbox` (one channel drained by a
main loop, for a process that hears the whole team), the :class:`Reactor` (a handler run
on zenoh's threads, for an agent), :class:`Publishers` declared once per key, and
:func:`alive_ids` (who is up, from liveliness tokens).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

import zenoh

from swarm.bus.config import GAME_PRIORITY
from swarm.keys import Keys

WAKE_CHUNK = "_inbox"  # an inbox's wake keys: <prefix>/_inbox/<zid>/<inbox id>


def wake_key(prefix: str, tail: str) -> str:
    """``<prefix>/_inbox/<tail>``, a key for the wakes of an inbox on ``prefix``: under
    the prefix, so the inbox's one subscriber (on the prefix) hears them
    (``clickswarm/**`` -> ``clickswarm/_inbox/TAIL``, ``clickswarm/s/**`` ->
    ``clickswarm/s/_inbox/TAIL``)."""
    base = prefix.removesuffix("/**")
    if base == prefix or not base or any(c in base for c in "*$#?"):
        raise ValueError(f"inbox prefix {prefix!r}: expected a key subtree such as "
                         "clickswarm/<session>/** (plain chunks, then /**)")
    return f"{base}/{WAKE_CHUNK}/{tail}"


class _Waker:
    """Puts an empty sample on the inbox's own wake key when a deadline passes, so a
    main thread blocked in the subscriber channel's ``recv()`` (which has no timeout)
    comes back. One thread per inbox, started at the first timed wait; it sleeps
    until the latest deadline it was given and is told only when one comes sooner."""

    def __init__(self, wake: Callable[[], None]) -> None:
        self._wake = wake
        self._cond = threading.Condition()
        self._deadline: float | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="inbox-waker", daemon=True)
        self._thread.start()

    def arm(self, deadline: float) -> None:
        with self._cond:
            sooner = self._deadline is None or deadline < self._deadline
            self._deadline = deadline
            if sooner:
                self._cond.notify()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()

    def _run(self) -> None:
        with self._cond:
            while not self._closed:
                left = None if self._deadline is None else self._deadline - time.monotonic()
                if left is None or left > 0:
                    self._cond.wait(left)
                    continue
                self._deadline = None
                self._wake()


class Inbox:
    """One channel for every subscription of a process that hears the whole team (the
    world, the recorder, the tracker, the operators), drained by its main loop.

    Samples of two subscribers of one session can arrive in either order even
    when one publisher sent them in order (zenoh-python calls each subscriber's
    callbacks on a thread of its own). So all data comes through ONE subscriber
    on the session's prefix (order kept per source, and causally through the
    router), filtered here by the key expressions the process asked for, and all
    state lives in the main thread.

    That subscriber hands samples over in a zenoh FIFO channel that the main
    thread reads: zenoh's receiving thread runs no Python (no GIL to take, no
    callback thread), which is the per-message cost of a process that hears a
    whole team. Whether a key is wanted is remembered per key. The channel's
    ``recv()`` has no timeout, so timed waits put an empty sample on the inbox's wake
    key, which lies under the prefix (:func:`wake_key`), a key subtree
    (``clickswarm/**``, ``clickswarm/<session>/**``). Items are ``(kind, key, payload)``.

    Liveliness changes come through their own subscriber into a FIFO channel of
    their own, also filled by zenoh's receiving thread, which a callback only wakes
    the main thread for. A data sample is held back while that channel has a change
    in it: a change that came before a sample (a robot's token gone, then the game's
    end) is taken before it, however late the callback's thread gets the GIL on a busy
    host.
    """

    MATCH_CACHE = 4096  # keys remembered; a flood of made-up keys only empties it
    CAPACITY = 1 << 14  # samples the channel holds before zenoh's receiving thread waits

    def __init__(self, session: zenoh.Session, prefix: str = "clickswarm/**") -> None:
        self.session = session
        self._wanted: tuple[zenoh.KeyExpr, ...] = ()
        self._match: dict[str, bool] = {}
        self._handles: list[Any] = []
        self._prefix = zenoh.KeyExpr(prefix)
        # the wake keys of this session's inboxes on this prefix (the only ones it hears:
        # they never leave their session); another inbox's are never data
        self._wakes = wake_key(prefix, f"{session.zid()}/")
        self._wake_key = f"{self._wakes}{id(self):x}"
        # a publisher of its own (not session.put: a call on the session while it closes
        # fails), whose samples never leave the session
        self._wake_pub = session.declare_publisher(
            self._wake_key, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        self._events: queue.SimpleQueue[tuple[str, str, bytes]] = queue.SimpleQueue()
        self._data: zenoh.Subscriber | None = None
        self._liveliness: list[Any] = []  # the channels of the liveliness subscribers
        self._held: zenoh.Sample | None = None  # a sample behind a liveliness change
        self._waker: _Waker | None = None

    def subscribe(self, key_expr: str, kind: str = "data") -> None:
        if kind == "liveliness":
            self._channel()
            channel = self.session.liveliness().declare_subscriber(
                key_expr, zenoh.handlers.FifoChannel(self.CAPACITY), history=True)
            self._liveliness.append(channel)
            self._handles.append(channel)
            self._handles.append(self.session.liveliness().declare_subscriber(
                key_expr, lambda _sample: self._wake(), history=True))
            return
        wanted = zenoh.KeyExpr(key_expr)
        if not self._prefix.includes(wanted) and "@" in key_expr:
            # a verbatim chunk (the world's relay, ``robot/*/@tick``): no wildcard of the
            # prefix matches it, so it comes on a subscriber of its own, queued as
            # liveliness is (in order for its own keys, not with the rest)
            def on_sample(sample: zenoh.Sample) -> None:
                if sample.kind == zenoh.SampleKind.PUT:
                    self._post(("data", str(sample.key_expr), sample.payload.to_bytes()))

            self._channel()
            self._handles.append(self.session.declare_subscriber(wanted, on_sample))
            return
        if not self._prefix.includes(wanted):
            raise ValueError(f"key {key_expr} is outside the inbox prefix {self._prefix}")
        self._wanted = (*self._wanted, wanted)
        self._match = {}
        self._channel()

    def _channel(self) -> zenoh.Subscriber:
        if self._data is None:
            self._data = self.session.declare_subscriber(
                self._prefix, zenoh.handlers.FifoChannel(self.CAPACITY))
            self._handles.append(self._data)
        return self._data

    def _post(self, item: tuple[str, str, bytes]) -> None:
        """An item from a subscriber of its own (a verbatim key): queued in
        arrival order, and the main thread woken for it."""
        self._events.put(item)
        self._wake()

    def _wake(self) -> None:
        try:
            self._wake_pub.put(b"")
        except zenoh.ZError:  # the session is closing: nobody is waiting any more
            pass

    def get(self, timeout: float | None) -> tuple[str, str, bytes] | None:
        """The next item, or None once ``timeout`` seconds passed (0: do not wait)."""
        channel = self._channel()
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            sample, self._held = self._held, None
            if sample is None and (sample := channel.try_recv()) is None:
                if (change := self._change()) is not None:
                    return change
                if deadline is not None:
                    if time.monotonic() >= deadline:
                        return None
                    if self._waker is None:
                        self._waker = _Waker(self._wake)
                    self._waker.arm(deadline)
                sample = channel.recv()
            if (change := self._change()) is not None:
                self._held = sample  # it came after the change
                return change
            key = str(sample.key_expr)
            if key == self._wake_key:
                try:
                    return self._events.get_nowait()
                except queue.Empty:
                    continue  # a deadline passed: the loop looks at the clock
            if sample.kind != zenoh.SampleKind.PUT:
                continue
            wanted = self._match.get(key)
            if wanted is None:
                wanted = self._learn(key, sample.key_expr)
            if wanted:
                return "data", key, sample.payload.to_bytes()

    def _change(self) -> tuple[str, str, bytes] | None:
        """The first liveliness change waiting, if any."""
        for channel in self._liveliness:
            if (sample := channel.try_recv()) is not None:
                put = sample.kind == zenoh.SampleKind.PUT
                return f"liveliness:{'put' if put else 'delete'}", str(sample.key_expr), b""
        return None

    def _learn(self, key: str, key_expr: zenoh.KeyExpr) -> bool:
        """Whether ``key`` is wanted, remembered (not a wake of another inbox)."""
        if len(self._match) >= self.MATCH_CACHE:
            self._match.clear()
        wanted = self._match[key] = not key.startswith(self._wakes) and any(
            w.intersects(key_expr) for w in self._wanted)
        return wanted

    def drain(self) -> Iterable[tuple[str, str, bytes]]:
        while (item := self.get(0)) is not None:
            yield item

    def close(self) -> None:
        """Stop the waker thread (the subscribers go with the session)."""
        if self._waker is not None:
            self._waker.close()


class Reactor:
    """Runs a process's handler on zenoh's own threads as samples come, one sample at a
    time (a lock), for a process that only reacts to few messages: an agent, which
    hears its ``robot/<id>/@tick`` and little else. There is no hand-over to a main
    thread, so a tick is answered as zenoh's raw ping-pong answers (in the callback
    that received it); the main thread only waits, and does its own periodic work
    under the same lock (:meth:`locked`).

    Each subscription keeps its own order; two do not keep one between them
    (zenoh-python calls each subscriber's callbacks on a thread of its own), so what
    must stay in order comes on one key expression (the world puts everything an
    agent steps by into its tick). ``stop`` ends the process (a signal, the handler
    when it is done, or an exception in the handler, which stops the reactor and is
    raised again by :meth:`wait` in the main thread)."""

    def __init__(self, session: zenoh.Session, handler: Callable[[str, str, bytes], None],
                 stop: threading.Event) -> None:
        self.session = session
        self._handler = handler
        self._lock = threading.Lock()
        self.stop = stop
        self._error: BaseException | None = None
        self._handles: list[Any] = []

    def subscribe(self, key_expr: str) -> None:
        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            with self._lock:
                if self._error is not None:
                    return
                try:
                    self._handler("data", str(sample.key_expr), sample.payload.to_bytes())
                except BaseException as exc:  # raised again in the main thread
                    self._error = exc
                    self.stop.set()

        self._handles.append(self.session.declare_subscriber(key_expr, on_sample))

    def locked(self) -> threading.Lock:
        """The lock the handler runs under, for the main thread's own work."""
        return self._lock

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` seconds or until stopped (True); raise what the handler
        raised."""
        stopped = self.stop.wait(timeout)
        if self._error is not None:
            raise self._error
        return stopped


class Publishers:
    """Publishers declared once per key and reused.

    Every message goes at ``GAME_PRIORITY``, so the game has its own queue on
    every link: a flood at zenoh's default priority (a stray tool, a sprayer of
    garbage) fills and drops only its own queue. Congestion control is zenoh's
    DROP (the link stays reliable; only a queue still full after 1 ms drops).
    BLOCK would be lossless for a slow consumer, but one dead link then stalls
    the router for every other process until the link comes back
    (eclipse-zenoh/zenoh#1876): a cut cable froze a whole team.
    Lossless delivery to healthy consumers comes from flow control instead: in
    lockstep nobody is more than one tick ahead, and the world stays within
    0.9 s of sim time of what the recorder has on disk.

    Nothing goes back to the publishing session itself (no process reads its own
    messages, and an agent would otherwise hear every one of them again).

    Declarations are never droppable, and one that the router must forward to a
    dead link stalls it the same way, so processes declare the publishers they
    know they will need up front (``keys``), not in the middle of a game."""

    def __init__(self, session: zenoh.Session, keys: Iterable[str] = ()) -> None:
        self.session = session
        self._pubs: dict[str, zenoh.Publisher] = {}
        for key in keys:
            self._declare(key)

    def _declare(self, key: str) -> zenoh.Publisher:
        pub = self._pubs[key] = self.session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.DROP, priority=GAME_PRIORITY,
            allowed_destination=zenoh.Locality.REMOTE)
        return pub

    def put(self, key: str, payload: bytes) -> None:
        pub = self._pubs.get(key) or self._declare(key)
        pub.put(payload)

    def matching(self, key: str) -> bool:
        """A subscriber of another session matches ``key`` now (zenoh's matching status):
        what a test or a bench waits for before a put that must be heard."""
        pub = self._pubs.get(key) or self._declare(key)
        status: Any = pub.matching_status  # a MatchingStatus (zenoh's stub says bool)
        return bool(status.matching)


def alive_ids(session: zenoh.Session, keys: Keys, role: str, timeout: float = 1.0) -> list[str]:
    """Ids of the processes of ``role`` whose liveliness tokens are up now."""
    ids = []
    for reply in session.liveliness().get(keys.alive(role), timeout=timeout):
        if reply.ok is not None:
            ids.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    return sorted(ids)
