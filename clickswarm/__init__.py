"""The ``clickswarm`` command: the top of the house, above every room it dispatches to."""
