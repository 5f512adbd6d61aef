"""The suite's own check (conftest's ``no_process_left_behind``) sees an orphaned grandchild."""

from __future__ import annotations

import os
import signal
import subprocess

from conftest import leftovers, pid_alive, processes

from swarm.localhost import wait_for


def test_an_orphaned_grandchild_is_found_until_it_is_stopped():
    before = processes()
    # a wrapper that starts its real program as a child and exits: the child is orphaned
    wrapper = subprocess.run(["sh", "-c", "sleep 30 >/dev/null 2>&1 & echo $!"],
                             capture_output=True, text=True, timeout=10)
    orphan = int(wrapper.stdout)
    try:
        assert pid_alive(orphan)
        left = leftovers(os.getpid(), before)
        assert orphan in left and "sleep 30" in left[orphan]
    finally:
        os.kill(orphan, signal.SIGKILL)
    wait_for(lambda: not pid_alive(orphan), 5, f"the orphan {orphan} did not go", 0.05)
    assert orphan not in leftovers(os.getpid(), before)
