"""The key names of one game session, ``clickswarm/<session>/...``, and ``RELAY``, the
verbatim chunk of the world's per-robot tick.

Plain names, no zenoh: the pure cores (an agent, the world, an operator's console) and
the key-to-message table (:func:`swarm.messages.message_type`) use them without a bus.
"""

from __future__ import annotations

# the last chunk of the world's tick for one robot (:meth:`Keys.relay`)
RELAY = "@tick"


class Keys:
    """Key expressions of one game session, all under ``clickswarm/<session>/``."""

    def __init__(self, session: str = "default") -> None:
        if not session or any(c in session for c in "/*$#?"):
            raise ValueError(f"session name {session!r}: expected a plain word")
        self.session = session
        self.prefix = f"clickswarm/{session}"

    def __call__(self, suffix: str) -> str:
        return f"{self.prefix}/{suffix}"

    @property
    def all(self) -> str:
        return f"{self.prefix}/**"

    @property
    def clock(self) -> str:
        return self("clock")

    @property
    def event(self) -> str:
        return self("event")

    @property
    def fleet_cmd(self) -> str:
        return self("fleet/cmd")

    def robot(self, robot: str, topic: str) -> str:
        return self(f"robot/{robot}/{topic}")

    def relay(self, robot: str) -> str:
        """The world's tick for one robot, ``robot/<id>/@tick``. ``@tick`` is a zenoh
        verbatim chunk: no wildcard matches it, so a process that hears the whole session
        (``**``: the recorder, the tracker, the operators, ``clickswarm echo``) does not
        get the copies the world relays to each robot; ``robot/*/@tick`` names them."""
        return self(f"robot/{robot}/{RELAY}")

    def auction(self, topic: str) -> str:
        return self(f"auction/{topic}")

    def alive(self, role: str, ident: str = "*") -> str:
        return self(f"alive/{role}/{ident}")

    def relative(self, key: str) -> str:
        """``clickswarm/<s>/robot/r1/pose`` -> ``robot/r1/pose``."""
        return key[len(self.prefix) + 1:] if key.startswith(self.prefix + "/") else key
