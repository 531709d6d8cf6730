"""``cosim tune``: a controller tuned for the user's plant and sensor, robust over draws.

Rooms below: the campaign's spec syntax, draws and dask engine (:mod:`cosim.campaign`). Modules:
the spec (:mod:`~cosim.tune.spec`), the search space on the controller FMU's parameters
(:mod:`~cosim.tune.space`), the robust objective (:mod:`~cosim.tune.score`), the evaluations on
dask (:mod:`~cosim.tune.evaluate`), the optimiser and the loop (:mod:`~cosim.tune.search`),
``best.toml`` (:mod:`~cosim.tune.best`), the report (:mod:`~cosim.tune.report`), the steps put
together (:mod:`~cosim.tune.tuner`) and the subcommand (:mod:`~cosim.tune.commands`).
"""

__all__: list[str] = []
