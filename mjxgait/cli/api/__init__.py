"""The Python API of the commands: :func:`~mjxgait.cli.api.sweep.run_sweep`,
:func:`~mjxgait.cli.api.simulation.run_simulation` and
:func:`~mjxgait.cli.api.sensitivity.run_sensitivity` do what ``python -m mjxgait.sweep``,
``simulate`` and ``sensitivity`` do and return a result object; each command parses its
arguments, calls one of them and prints. They live in the shell layer because they write
the run folder's reports (:mod:`mjxgait.output`) with the run's provenance; the
orchestration itself is the scenario layer's (:mod:`mjxgait.scenario.runs`,
:mod:`mjxgait.scenario.sensitivity_problem`)."""
