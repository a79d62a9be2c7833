"""Gait events and gait measures: one event system for every reported number.

- :mod:`~mjxgait.analysis.gait.ops`: fixed-shape helpers (edges, runs, first k events, the
  NaN-masked mean, distance before a fall);
- :mod:`~mjxgait.analysis.gait.events`: the chatter-proof per-foot events (hysteresis, heel
  strike = loaded onset after >= 0.2 s unloaded, toe-off);
- :mod:`~mjxgait.analysis.gait.measures`: jittable measures from those events (timing,
  stance, double support, flight, step asymmetry, vGRF peaks, knee / ankle / trunk, curves
  against the human reference aligned at heel strike);
- :mod:`~mjxgait.analysis.gait.summary`: the JSON ``gait`` dict and the acceptance bands;
- :mod:`~mjxgait.analysis.gait.fidelity`: gait-lab measures of how human a gait looks;
- :mod:`~mjxgait.analysis.gait.costs`: physiological objective terms (after SCONE);
- :mod:`~mjxgait.analysis.gait.thesis_cycle`: the thesis's own §4.1 10-event rule, only for
  comparison with the thesis.

Nothing is re-exported here: each name has one import path, its module's.
"""
