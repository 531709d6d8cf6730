"""The co-simulation engine: what any SSP/FMI 2.0/3.0 user needs; knows nothing of the paper.

* :mod:`cosim.engine.master` -- the fmpy-driven master (Gauss-Seidel/Jacobi, multirate, loops),
  its rooms :mod:`~cosim.engine.units` (FMI 2.0/3.0 components: loading, logging, values),
  :mod:`~cosim.engine.order` (step order, delays, algebraic loops), :mod:`~cosim.engine.plan`
  (a run's buffers and calls), :mod:`~cosim.engine.loopgen` (the generated loop) and
  :mod:`~cosim.engine.session` (one run in progress, its result and its saved states);
* :mod:`cosim.engine.ssp` -- SSP 1.0 systems: read, write, schema check;
* :mod:`cosim.engine.results` -- result files (CSV, npz) and the sampled-data alignment;
* :mod:`cosim.engine.safe_archive` -- untrusted archives and XML, checked before use;
* :mod:`cosim.engine.fmu_checks` -- an FMU's names and GUID, checked before it is loaded;
* :mod:`cosim.engine.validate` -- FMU validation (fmpy's checks plus the master's);
* :mod:`cosim.engine.bounds` -- bounds on steps, times, record sizes and parameter values;
* :mod:`cosim.engine.isolate` -- the crash-isolating child process (rows streamed to the
  parent, time limit, dies with its parent), used by ``cosim run`` and the campaigns;
* :mod:`cosim.engine.crosscheck` -- ``cosim crosscheck``: one system across masters;
* :mod:`cosim.engine.connect` -- ``cosim connect``: an SSP from controller, plant, reference
  and sensor FMUs, connected by their variable names;
* :mod:`cosim.engine.plot` -- the figures of ``cosim plot`` (panels; outputs over their
  references with the error);
* :mod:`cosim.engine.commands` -- the ``cosim run``, ``validate`` and ``plot`` subcommands.

Imports nothing above it (never :mod:`cosim.study` or :mod:`cosim.campaign`).
"""
