"""The session in a rerun .rrd file: ``clickswarm record``, ``inspect`` and ``replay``.

A recording (docs/recording.md) holds two layers:

- lossless: every valid bus payload, verbatim, as the text component
  ``payload`` of entity ``bus`` beside its relative ``key`` (``robot/r1/state``), on
  the ``arrival`` sequence timeline (the order the recorder received them), plus
  ``tick`` and ``sim_time``; liveliness changes as ``liveliness`` on ``bus/alive``
  (key ``alive/<role>/<id>``). :mod:`swarm.recording.reader` reads them back (the miner and the
  MCAP export read nothing else);
- visual, after Rerun's examples: the arena static, robots as points with a
  heading arrow coloured by mode, paths as line strips, the closest pair
  distance as a scalar, events, commands and right-of-way as text logs.

One module each:

- :mod:`.rerun_log`: everything written to rerun, the only module here that calls
  it: the stream, :func:`~.rerun_log.blueprint`, the ``log_*`` functions and the
  columns they send, and the named rows they take;
- :mod:`.recorder`: :class:`~.recorder.Recorder` (bus samples in, rows out, no zenoh)
  and the ``record`` process around it: its loop, when it flushes, the disk flusher;
- :mod:`.replay`: the ``inspect`` and ``replay`` commands, on a finished recording.

Nothing is imported here: ``clickswarm record`` loads the recorder alone.
"""
