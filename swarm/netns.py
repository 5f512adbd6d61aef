"""A team on several hosts on one machine: hosts made of Linux network namespaces.

A tool for trying what a team spread over a lab's machines does (a router per
host, a cut cable, a hundred robots) on one machine; the multi-host tests and the
benches (``bench/partition.py``, ``bench/hosts100.py``) use it, and so can a
script of one's own::

    hosts = Hosts(("a", "b"), per_host=True)
    try:
        hosts.build()
        hosts.start_routers(Path("logs"))
        hosts.run("r", "world", "--connect", hosts.endpoint("r"), log=Path("logs/world.log"))
        hosts.run("a", "agent", "--id", "r1", "--connect", hosts.endpoint("a"),
                  log=Path("logs/r1.log"))
        hosts.set_link("a", up=False)  # cut host a's cable
    finally:
        hosts.destroy()

Namespace ``r`` holds the team's main router (and the world); every other host
(``a``, ``b``, ...) is its own namespace joined to ``r`` by a veth pair, and the
calling process reaches ``r`` through one more veth (``t``). Each link is its own
/24 inside 10.<n>.0.0/16; nothing leaves the namespaces made here, which
``destroy()`` deletes.

Two router layouts (``per_host``):
- one router: every process connects to the router on ``r`` across its link;
- a router per host (what the README's multi-host section recommends): each
  host's processes connect to a router on that host's own loopback, and that
  router connects to the one on ``r``. A cut host is then ONE dead link for the
  main router, whatever the number of processes behind it (a router forwarding
  a dead process's undeclarations to other dead links of the same cut stalled
  for seconds: eclipse-zenoh/zenoh#1876).

Needs root and iproute2 (``ip netns``).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

# imported here, not at clean-up: an import that failed then (a broken tree) left every
# namespace and process of a failed bench behind
from swarm.localhost import stop_process, wait_for

ROOT = Path(__file__).resolve().parents[1]  # where ``python -m clickswarm`` finds this package
PORT = 17447
ROUTER_UP_S = 15.0  # a router's "listening on" line, at most this long after its start


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


def netns_available() -> str | None:
    """Why network namespaces cannot be made here, or None when they can."""
    if os.geteuid() != 0:
        return "needs root to create network namespaces"
    if shutil.which("ip") is None:
        return "needs iproute2 (apt-get install iproute2)"
    probe = f"csprobe{os.getpid() % 100000}"
    try:
        ip("netns", "add", probe)
        ip("netns", "del", probe)
    except (subprocess.CalledProcessError, OSError) as exc:
        return f"ip netns does not work here: {exc}"
    return None


def ready_for_hosts(script: str) -> bool:
    """For a script's main thread: True when namespaces can be made here, SIGTERM then
    exiting as Ctrl-C does, through the clean-up (``Hosts.destroy`` in a ``finally``) of
    every namespace and process; else it says why ``script`` is skipped."""
    why = netns_available()
    if why:
        print(f"{script} skipped: {why}")
        return False
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    return True


class Hosts:
    """Namespace ``r`` plus one namespace per name of ``far`` (each a veth to ``r``),
    plus a veth from the caller's own namespace to ``r`` (link ``t``)."""

    def __init__(self, far: tuple[str, ...] = ("a", "b"), per_host: bool = False) -> None:
        if "r" in far or "t" in far:
            raise ValueError(f"host names {far}: 'r' and 't' are taken")
        tag = os.getpid() % 100000
        self.net = 64 + os.getpid() % 128
        self.far = far
        self.per_host = per_host
        self.links = (*far, "t")
        self.ns = {h: f"cs{tag}{h}" for h in ("r", *far)}
        self.cable = {h: (f"cs{tag}r{h}", f"cs{tag}{h}r") for h in self.links}
        self.created: list[str] = []
        self.procs: list[subprocess.Popen] = []

    def addr(self, link: str, side: int) -> str:
        """Side 1 (on ``r``) or 2 (the far end) of ``link``."""
        return f"10.{self.net}.{self.links.index(link) + 1}.{side}"

    def endpoint(self, host: str) -> str:
        """Where the processes of ``host`` connect: its own router, or the main one."""
        if host == "r" or self.per_host:
            return f"tcp/127.0.0.1:{PORT}"
        return f"tcp/{self.addr(host, 1)}:{PORT}"

    def build(self) -> None:
        for ns in self.ns.values():
            ip("netns", "add", ns)
            self.created.append(ns)
            ip("-n", ns, "link", "set", "lo", "up")
        for link, (r_end, far_end) in self.cable.items():
            ip("link", "add", r_end, "type", "veth", "peer", "name", far_end)
            ip("link", "set", r_end, "netns", self.ns["r"])
            ip("-n", self.ns["r"], "addr", "add", f"{self.addr(link, 1)}/24", "dev", r_end)
            ip("-n", self.ns["r"], "link", "set", r_end, "up")
            where = ["-n", self.ns[link]] if link != "t" else []
            if link != "t":
                ip("link", "set", far_end, "netns", self.ns[link])
            ip(*where, "addr", "add", f"{self.addr(link, 2)}/24", "dev", far_end)
            ip(*where, "link", "set", far_end, "up")

    def set_link(self, link: str, up: bool) -> None:
        ip("-n", self.ns["r"], "link", "set", self.cable[link][0], "up" if up else "down")

    def run(self, host: str, *argv: str, log: Path) -> subprocess.Popen:
        """Start ``clickswarm -v ARGV`` on ``host`` (stderr to ``log``); ``stop()`` ends it."""
        return self.exec(host, [sys.executable, "-m", "clickswarm", "-v", *argv], log)

    def exec(self, host: str, command: list[str], log: Path) -> subprocess.Popen:
        """Start ``command`` on ``host`` (stdout and stderr to ``log``); ``stop()`` ends it.
        ``ip netns exec`` execs the command, so the pid is the command's."""
        with open(log, "w") as out:
            proc = subprocess.Popen(["ip", "netns", "exec", self.ns[host], *command], cwd=ROOT,
                                    stdout=out, stderr=subprocess.STDOUT, text=True)
        self.procs.append(proc)
        return proc

    def start_routers(self, logs: Path) -> None:
        """The main router on ``r`` (listening on every link), and with ``per_host`` one
        router on each far host, on its loopback, connected to the main one; returns once
        each says it listens."""
        started = [(self.run("r", "router", "--listen", f"tcp/0.0.0.0:{PORT}",
                             log=logs / "router.log"), logs / "router.log")]
        for h in self.far if self.per_host else ():
            log = logs / f"router-{h}.log"
            started.append((self.run(h, "router", "--listen", f"tcp/127.0.0.1:{PORT}",
                                     "--connect", f"tcp/{self.addr(h, 1)}:{PORT}", log=log),
                            log))
        for proc, log in started:
            self._wait_listening(proc, log)

    @staticmethod
    def _wait_listening(proc: subprocess.Popen, log: Path) -> None:
        """Until the router ``proc`` logs that it listens (``clickswarm router``'s line);
        RuntimeError, with its log, if it exits first."""
        def alive() -> None:
            if proc.poll() is not None:
                raise RuntimeError(f"router exited with status {proc.returncode}: "
                                   f"{log.read_text()[-600:]}")

        wait_for(lambda: " listening on " in log.read_text(), ROUTER_UP_S,
                 f"the router logging to {log} did not listen", 0.05, alive)

    def stop(self) -> None:
        """Stop every process started here, each by its pid: all are told (SIGTERM) at
        once, the last started first, then each is waited for (killed after 5 s)."""
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.terminate()
        for proc in reversed(self.procs):
            stop_process(proc)

    def destroy(self) -> None:
        try:
            self.stop()
        finally:  # the namespaces go even if stopping failed
            for ns in self.created:
                subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
            subprocess.run(["ip", "link", "del", self.cable["t"][1]], capture_output=True,
                           timeout=10)
