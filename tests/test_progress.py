"""The progress helper of experiment, demo and mine: a bar on a terminal, lines elsewhere."""

from __future__ import annotations

import io

from swarm.progress import Progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_when_not_a_terminal():
    out = io.StringIO()
    with Progress(10, "experiment", unit="game", stream=out) as bar:
        for k in range(1, 11):
            bar.done(f"fixed A seed {k}: 0 collisions")
    lines = out.getvalue().splitlines()
    assert lines[0] == "experiment: [ 1/10] fixed A seed 1: 0 collisions"
    assert lines[-1] == "experiment: [10/10] fixed A seed 10: 0 collisions"
    assert len(lines) == 10


def test_a_bar_with_count_rate_and_time_left_on_a_terminal():
    out = Terminal()
    bar = Progress(4, "mine", unit="recording", stream=out)
    bar.done("a.rrd: 300 ticks, 2 clicks")
    bar.done("b.rrd: 300 ticks, 0 clicks")
    text = out.getvalue()
    assert "mine: [1/4] a.rrd: 300 ticks, 2 clicks\n" in text
    last = text.replace("\r", "\n").splitlines()[-1]
    assert "2/4" in last and "recording/s" in last and "<" in last  # count, rate, time left
    bar.close()


def test_quiet_prints_nothing():
    out = Terminal()
    with Progress(3, "x", stream=out, quiet=True) as bar:
        bar.done("one")
    assert out.getvalue() == ""
