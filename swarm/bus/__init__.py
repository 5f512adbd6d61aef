"""The zenoh bus, as every process uses it: ``from swarm import bus``.

- :mod:`swarm.bus.config`: where a process finds the bus (:class:`BusOptions`, the
  ``--connect/--listen/--zenoh-config/--session`` flags), the zenoh configuration made
  from them, the warning for a router anyone may use, and opening a session;
- :mod:`swarm.bus.pubsub`: hearing and speaking on it (:class:`Inbox`, :class:`Reactor`,
  :class:`Publishers`, :func:`alive_ids`).

Names that live elsewhere come through here too, so that one import serves a process:
the key names (:mod:`swarm.keys`: no zenoh), the key-to-message table
(:func:`swarm.messages.message_type`, beside the schemas) and the stop on SIGINT/SIGTERM
(:mod:`swarm.localhost`, with this host's processes).
"""

from swarm.bus.config import (
    DEFAULT_ENDPOINT,
    GAME_PRIORITY,
    HOSTS_SECTION,
    LEASE_MS,
    RECONNECT_MS,
    BusOptions,
    add_bus_arguments,
    endpoints,
    exposure_warning,
    make_config,
    open_session,
    probe_session,
)
from swarm.bus.pubsub import Inbox, Publishers, Reactor, alive_ids
from swarm.keys import RELAY, Keys
from swarm.localhost import set_on_signals, stop_on_signals
from swarm.messages import message_type

__all__ = [
    "DEFAULT_ENDPOINT",
    "GAME_PRIORITY",
    "HOSTS_SECTION",
    "LEASE_MS",
    "RECONNECT_MS",
    "RELAY",
    "BusOptions",
    "Inbox",
    "Keys",
    "Publishers",
    "Reactor",
    "add_bus_arguments",
    "alive_ids",
    "endpoints",
    "exposure_warning",
    "make_config",
    "message_type",
    "open_session",
    "probe_session",
    "set_on_signals",
    "stop_on_signals",
]
