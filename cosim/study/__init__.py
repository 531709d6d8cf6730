"""The paper's study: its five runs, in-process and through the FMUs, metrics, figures, report.

* :mod:`cosim.study.experiments` -- the runs (``PAPER_RUNS``), the paper's claims, the results;
* :mod:`cosim.study.inprocess` -- the monolithic in-process closed loop (no FMI);
* :mod:`cosim.study.paper_fmu` -- the same runs through the FMUs under the engine's master;
* :mod:`cosim.study.paper_ssp` -- the paper's loop as an SSP system;
* :mod:`cosim.study.metrics` -- tracking, control-effort and chattering metrics;
* :mod:`cosim.study.plots`, :mod:`cosim.study.report` -- figures and ``report.md``;
* :mod:`cosim.study.commands` -- the ``cosim paper`` subcommand.

Imports the engine (:mod:`cosim.engine`) and the math packages, never :mod:`cosim.campaign`.
"""
