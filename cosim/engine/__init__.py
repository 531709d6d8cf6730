"""The co-simulation engine: what any SSP/FMI 2.0 user needs; knows nothing of the paper.

* :mod:`cosim.engine.master` -- the fmpy-driven master (Gauss-Seidel/Jacobi, multirate, loops);
* :mod:`cosim.engine.ssp` -- SSP 1.0 systems: read, write, schema check;
* :mod:`cosim.engine.results` -- result files (CSV, npz) and the sampled-data alignment;
* :mod:`cosim.engine.safe_archive` -- untrusted archives and XML, checked before use;
* :mod:`cosim.engine.validate` -- FMU validation (fmpy's checks plus the master's);
* :mod:`cosim.engine.commands` -- the ``cosim run``, ``validate`` and ``plot`` subcommands.

Imports nothing above it (never :mod:`cosim.study` or :mod:`cosim.campaign`).
"""
