"""Applications on top of the library: the ``coopnav`` command and its subcommands.

:mod:`~planner.app.console` is the entry point; each subcommand is a module with
``main(argv, prog) -> int`` (``plan`` is :mod:`~planner.app.cli`, also ``plan.py``).
The output set, the log, the figures, the OMPL benchmark, sweeps and the
documentation's generated tables live here too.
"""
