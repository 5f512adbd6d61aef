"""Recorder CPU per message, offline: one lockstep game's bus stream fed to the recorder.

Plays one lockstep game (default A, seed 1, policy none) recorded, reads back the
bus stream it holds (payloads and liveliness changes, in arrival order), then
feeds that stream to the recorder of a tree in a child process, as the recorder's
loop would for a file-only recording, at ``--speed`` times real time: a tree with a
journal (``JournalTaker``) takes each sample into it, writes it once ``FLUSH_SIM_S``
of sim time went by, and builds the .rrd from it after the game; an older one hands
each sample to :class:`swarm.recording.recorder.Recorder` (``handle``), writes and
flushes the file once ``FLUSH_SIM_S`` went by, robot visuals once every
``VISUALS_FILE_S`` of wall time (``VISUALS_S`` in a tree without it). No bus, no other
process: only the recorder's own work. Prints, per run (the median of ``--repeats``
games):

- handle: main-thread CPU per message as it comes;
- flush: main-thread CPU per write (and flush of the file) during the game;
- after the game: main-thread CPU building the .rrd from the journal, per game;
- process: CPU of the whole process (rerun's encoder and writer threads too) per
  message, writes and the building after the game included.

``--baseline-path DIR`` runs the same stream through the recorder of another
tree (e.g. ``git archive 534b77e | tar -x -C /tmp/base``; a tree from before
``swarm/recording/`` has ``swarm/recorder.py``), alternately with this one, and prints
this/baseline. Every run's file is read back: it must hold every payload of the
stream, in order.

    python bench/recorder_cpu.py [--config A] [--baseline-path DIR] [--repeats 20]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
SESSION = "bench"
FIGURES = ("handle_us", "flush_ms", "after_ms", "process_us")


def record_stream(config: str, out: Path) -> list[tuple[str, str, str]]:
    """``(kind, key, payload)`` of every sample a recorder took in during one game."""
    from swarm import bus
    from swarm.recording import reader
    from swarm_launch.launch import PlayOptions, play

    rrd_file = out.with_suffix(".rrd")
    play(PlayOptions(config=config, seed=1, record=str(rrd_file)))
    keys = bus.Keys(SESSION)
    items = [(a, "data", keys(k), p.decode()) for a, k, p in reader.read_payloads(rrd_file)]
    items += [(a.arrival, "liveliness:" + ("put" if a.alive else "delete"),
               keys(f"alive/{a.role}/{a.ident}"), "") for a in reader.read_liveliness(rrd_file)]
    return [item[1:] for item in sorted(items)]


def run_worker(stream: Path, config: str, repeats: int, speed: float, out: Path) -> dict:
    """In the child: ``repeats`` games through the recorder of whatever tree is imported."""
    import swarm
    from swarm import arena, bus

    # by the tree's own files: the editable install finds swarm.recording in the working
    # tree for a baseline tree without it
    if (Path(swarm.__file__).parent / "recorder.py").is_file():  # from before swarm/recording/
        from swarm import recorder  # type: ignore[attr-defined]

        open_stream = recorder.open_stream
    else:
        from swarm.recording import recorder
        from swarm.recording.rerun_log import open_stream
    items = [(kind, key, payload.encode()) for kind, key, payload in
             json.loads(stream.read_text())]
    game = arena.load_game(config)
    keys = bus.Keys(SESSION)
    visuals_s = getattr(recorder, "VISUALS_FILE_S", recorder.VISUALS_S)  # no live viewer
    journal = hasattr(recorder, "JournalTaker")  # a file-only game into a journal first
    runs = []
    for _ in range(repeats):
        rec = open_stream(str(out), None, game.arena)
        r = recorder.Recorder(rec, keys, game)
        if journal:
            from swarm.recording.journal import JournalWriter, journal_of

            sink = recorder.JournalTaker(JournalWriter(journal_of(out), SESSION, config), keys)
        else:
            sink = r
        # the first visuals once visuals_s went by, as in the loop
        flush_s, flushes, next_visuals = 0.0, 0, visuals_s * speed
        cpu0, main0 = time.process_time(), time.thread_time()
        for item in items:
            sink.handle(*item)
            if sink.t_s - sink.flushed_t_s >= recorder.FLUSH_SIM_S:
                t0 = time.thread_time()
                visuals = sink.t_s >= next_visuals
                if visuals:
                    next_visuals = sink.t_s + visuals_s * speed
                sink.write(visuals)
                if not journal:
                    rec.flush(timeout_sec=5.0)
                flush_s += time.thread_time() - t0
                flushes += 1
        t0 = time.thread_time()
        if journal:  # the game is over: the recording built from the journal
            sink.journal.close()
            flush_s += time.thread_time() - t0
            t0 = time.thread_time()
            recorder.fill(r, journal_of(out))
            after_s = time.thread_time() - t0
        else:
            r.flush()
            flush_s += time.thread_time() - t0
            after_s = 0.0
        main_s, cpu_s = time.thread_time() - main0, time.process_time() - cpu0
        rec.disconnect()
        n = len(items)
        runs.append({"handle_us": 1e6 * (main_s - flush_s - after_s) / n,
                     "flush_ms": 1e3 * flush_s / (flushes + 1),
                     "after_ms": 1e3 * after_s,
                     "process_us": 1e6 * cpu_s / n, "flushes": flushes + 1})
    return {k: statistics.median(r.get(k, 0.0) for r in runs) for k in (*FIGURES, "flushes")}


def run_tree(tree: Path, stream: Path, args: argparse.Namespace, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{tree / 'operator'}")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(stream),
           "--config", args.config, "--repeats", str(args.repeats), "--speed", str(args.speed),
           "--out", str(out)]
    done = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, timeout=600,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"recorder of {tree}: {done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="A", help="the game whose stream is fed (A)")
    parser.add_argument("--baseline-path", type=Path, metavar="DIR",
                        help="a tree whose recorder is the baseline")
    parser.add_argument("--repeats", type=int, default=20, help="games per run (median)")
    parser.add_argument("--blocks", type=int, default=3, help="runs of each tree, alternating")
    parser.add_argument("--speed", type=float, default=60.0,
                        help="the game's real-time factor, for how often visuals are written")
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if args.worker:
        print(json.dumps(run_worker(args.worker, args.config, args.repeats, args.speed,
                                    args.out)))
        return 0
    sys.path.insert(0, str(HERE))
    from swarm.recording import reader

    trees = {"this tree": HERE}
    if args.baseline_path:
        if not any((args.baseline_path / "swarm" / f).is_file()
                   for f in ("recording/recorder.py", "recorder.py")):
            raise SystemExit(f"--baseline-path {args.baseline_path}: no recorder there "
                             "(swarm/recording/recorder.py or swarm/recorder.py)")
        trees = {"baseline": args.baseline_path.resolve(), **trees}
    with tempfile.TemporaryDirectory() as tmp:
        stream = Path(tmp) / "stream.json"
        items = record_stream(args.config, stream)
        stream.write_text(json.dumps(items))
        payloads = [p.encode() for kind, _, p in items if kind == "data"]
        results: dict[str, list[dict]] = {name: [] for name in trees}
        for block in range(args.blocks):
            for name, tree in trees.items():
                out = Path(tmp) / f"run{block}-{name.replace(' ', '_')}.rrd"
                results[name].append(run_tree(tree, stream, args, out))
                got = [p for _, _, p in reader.read_payloads(out)]
                if got != payloads:
                    raise SystemExit(f"{name}: the file holds {len(got)} payloads, not the "
                                     f"{len(payloads)} of the stream (or not in order)")
    flushes = results["this tree"][0]["flushes"]
    print(f"recorder CPU, game {args.config}: {len(items)} samples, {flushes:.0f} flushes, "
          f"visuals as at x{args.speed:g}; median of {args.blocks} runs x {args.repeats} games")
    names = list(trees)
    print(f"{'':<24}" + "".join(f"{n:>12}" for n in names)
          + (f"{'this/baseline':>15}" if len(names) == 2 else ""))
    labels = {"handle_us": "handle us/msg", "flush_ms": "write+flush ms/flush",
              "after_ms": "after the game ms", "process_us": "process CPU us/msg"}
    for fig in FIGURES:
        vals = [statistics.median(r[fig] for r in results[n]) for n in names]
        line = f"{labels[fig]:<24}" + "".join(f"{v:>12.3f}" for v in vals)
        if len(vals) == 2 and vals[0]:
            line += f"{vals[1] / vals[0]:>15.2f}"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
