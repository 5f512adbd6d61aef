"""The inbox on a session's own prefix (``clickswarm/<session>/**``): a timed get comes
back when its time is up, liveliness wakes it, and another inbox's wakes are not data.

Its wake key lies under its prefix: one under ``clickswarm/_inbox/`` (as it was, from the
prefix's first chunk) never reached a subscriber on ``clickswarm/<session>/**``, so a timed
get waited for ever. One peer session and no router: all of it stays in the session."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest
import zenoh
from conftest import free_port

from swarm import bus
from swarm.bus.pubsub import wake_key

KEYS = bus.Keys("bustest")
HANG_S = 10.0  # a get that has not come back by then never will


@pytest.fixture
def session() -> Iterator[zenoh.Session]:
    options = bus.BusOptions(listen=(f"tcp/127.0.0.1:{free_port()}",))
    with zenoh.open(bus.make_config(options, "peer")) as s:
        yield s


def timed_get(inbox: bus.Inbox, timeout: float) -> tuple[object, float]:
    """``inbox.get(timeout)`` on a thread of its own: what it gave, and how long it took
    (the test fails, rather than hang, when it does not come back)."""
    got: list[object] = []
    start = time.monotonic()
    thread = threading.Thread(target=lambda: got.append(inbox.get(timeout)), daemon=True)
    thread.start()
    thread.join(HANG_S)
    assert not thread.is_alive(), f"get({timeout}) still waits after {HANG_S} s"
    return got[0], time.monotonic() - start


@pytest.mark.parametrize("prefix", [KEYS.all, "clickswarm/**"])
def test_a_timed_get_with_nothing_to_get_returns_none_after_its_timeout(session, prefix):
    inbox = bus.Inbox(session, prefix)
    inbox.subscribe(KEYS.robot("*", "state"))
    try:
        got, took = timed_get(inbox, 0.2)
        assert got is None
        assert took >= 0.2
        assert timed_get(inbox, 0)[0] is None  # and again, without waiting
    finally:
        inbox.close()


def test_data_and_liveliness_come_to_an_inbox_on_the_session_prefix(session):
    inbox = bus.Inbox(session, KEYS.all)
    inbox.subscribe(KEYS.robot("*", "state"))
    inbox.subscribe(KEYS.alive("agent"), "liveliness")
    try:
        token = session.liveliness().declare_token(KEYS.alive("agent", "r1"))
        assert timed_get(inbox, HANG_S / 2)[0] == (
            "liveliness:put", KEYS.alive("agent", "r1"), b"")
        session.put(KEYS.robot("r1", "state"), b"{}")
        assert timed_get(inbox, HANG_S / 2)[0] == ("data", KEYS.robot("r1", "state"), b"{}")
        token.undeclare()
    finally:
        inbox.close()


def test_another_inbox_wakes_are_not_data(session):
    hears_all, other = bus.Inbox(session, KEYS.all), bus.Inbox(session, KEYS.all)
    hears_all.subscribe(KEYS.all)
    other.subscribe(KEYS.clock)
    try:
        assert timed_get(other, 0.1)[0] is None  # its waker puts on its wake key
        session.put(KEYS.clock, b"{}")
        assert timed_get(hears_all, HANG_S / 2)[0] == ("data", KEYS.clock, b"{}")
        assert timed_get(hears_all, 0.2)[0] is None
    finally:
        hears_all.close()
        other.close()


def test_the_wake_key_lies_under_the_prefix():
    assert wake_key("clickswarm/**", "z/1") == "clickswarm/_inbox/z/1"  # as before
    assert wake_key(KEYS.all, "z/1") == "clickswarm/bustest/_inbox/z/1"
    for prefix in ("clickswarm/*/**", "clickswarm/bustest/clock", "**"):
        with pytest.raises(ValueError) as error:
            wake_key(prefix, "z/1")
        assert str(error.value) == (f"inbox prefix '{prefix}': expected a key subtree such as "
                                    "clickswarm/<session>/** (plain chunks, then /**)")
