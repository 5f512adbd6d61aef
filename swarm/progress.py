"""Progress of a long run: experiment and demo games, recordings being mined.

On a terminal, a tqdm bar with the count, the rate and the time left, each item's line
printed above it; anywhere else (a pipe, a log file, a test) only the item's line, one per
item: ``experiment: [ 3/45] all-fixed A seed 3: 0 collisions, ...``.
"""

from __future__ import annotations

import sys
from typing import Any, TextIO


class Progress:
    """``done(line)`` once per item; closes itself after the last one (or on ``with`` exit)."""

    def __init__(self, total: int, what: str, unit: str = "it", stream: TextIO | None = None,
                 quiet: bool = False) -> None:
        self.total, self.what, self.n, self.quiet = total, what, 0, quiet
        self.stream = stream if stream is not None else sys.stderr
        self.bar: Any = None
        if not quiet and self.stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=what, unit=f" {unit}", file=self.stream,
                            dynamic_ncols=True, mininterval=0)  # items take seconds

    def done(self, line: str) -> None:
        self.n += 1
        if self.quiet:
            return
        text = f"{self.what}: [{self.n:>{len(str(self.total))}}/{self.total}] {line}"
        if self.bar is None:
            print(text, file=self.stream, flush=True)
            return
        self.bar.write(text, file=self.stream)
        self.bar.update(1)
        if self.n >= self.total:
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
