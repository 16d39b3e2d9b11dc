"""Sweeps and Monte Carlo studies: many offline runs on a distributed engine (Dask).

Command line: ``jem_sweep run SPEC.yaml --out DIR`` and ``jem_sweep report DIR``
(:mod:`jem_bringup.sweep.cli`, docs/robustness.md).

As a library (what a study of its own, e.g. a model identification, calls)::

    from jem_bringup.sweep import run_samples, sweep, run_sample

    samples = [
        {"id": "a", "scenario": "params/scenarios/sim2.yaml", "end_time": 5.0,
         "controller_model": {"mass": [0.1] * 12}, "values": {"mass_error": 0.1}},
        {"id": "b", "scenario": "params/scenarios/sim2.yaml", "end_time": 5.0,
         "plant": {"stiffness": [6000.0, 6000.0, 6000.0]}},
    ]
    rows = run_samples(samples)                  # local cluster, one worker per core
    rows = run_samples(samples, address="tcp://head:8786")   # a running cluster
    rows = sweep(samples, "out/study")           # resumable, rows.jsonl + table.parquet

- A sample is a dict (keys in :mod:`jem_bringup.sweep.sample`): ``id``, ``scenario``,
  and optionally ``plant`` / ``controller`` parameters, ``plant_model`` /
  ``controller_model`` relative link errors, ``end_time``, ``bag``, ``values``.
- :func:`run_samples` returns one row per sample in the order given: every
  ``summary.json`` field, ``id``, ``outcome`` (completed, diverged, failed, error,
  crashed), ``bag`` and the ``values`` as ``x.<name>``. Keyword ``task`` replaces
  :func:`run_sample` by any module-level function ``dict -> dict`` (it runs in the
  workers; it should catch its own failures as ``run_sample`` does), ``on_row`` sees each
  row as it arrives, ``workers`` sizes the local cluster.
- :func:`sweep` is the same into a folder, skipping ids already recorded there.
- :func:`jem_bringup.sweep.spec.expand` turns a spec file into samples.
"""

from jem_bringup.sweep.engine import EngineError, read_table, run_samples, sweep, write_table
from jem_bringup.sweep.sample import perturbed_model, run_sample

__all__ = [
    "EngineError",
    "perturbed_model",
    "read_table",
    "run_sample",
    "run_samples",
    "sweep",
    "write_table",
]
