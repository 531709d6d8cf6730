"""Co-simulation of FMI 2.0 FMUs: an engine, the paper's study, campaigns, and the CLI.

Rooms, each importing only the ones below it: :mod:`cosim.engine` (master, SSP systems,
results, safe archives, validation) < :mod:`cosim.study` (the paper's runs, metrics, figures,
report) < :mod:`cosim.campaign` (parameter campaigns on dask) < :mod:`cosim.cli` (the ``cosim``
command). ``cosim.master``, ``cosim.ssp``, ``cosim.results`` and ``cosim.metrics`` are
compatibility shims over the rooms.
"""

__version__ = "0.1.0"
