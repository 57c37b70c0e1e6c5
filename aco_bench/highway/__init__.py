"""The highway-env scenario family (``highway:intersection``, ``highway:roundabout``, ``highway:merge``
and their ``-test`` twins) behind the town world's observation/action contract; see docs/HIGHWAY.md.

:mod:`aco_bench.highway.scenarios` is the registry (no highway-env import); :mod:`aco_bench.highway.env`
is the gymnasium environment.
"""
