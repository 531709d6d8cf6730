"""The one house of FMI export code: every FMU of the project, every backend.

Modules (flat, one concern each):

* :mod:`fmu_export.declaration` -- one declaration per FMU: the model packages' plain-data
  declarations (``fmu_controller.declaration``, ``fmu_plant.declaration``) read and checked;
  every rendering below is made from it;
* :mod:`fmu_export.model_description` -- the variable table (``Var``), ``format_real`` and the
  rendering of a complete FMI 2.0 ``modelDescription.xml`` (pure Python);
* :mod:`fmu_export.pythonfmu_adapter` -- the pythonfmu slave base (error containment, deep FMU
  state, grid timing); :mod:`fmu_export.fmu_slaves` -- the pythonfmu slaves, one generic slave
  over a declaration and the model package's stepper;
* :mod:`fmu_export.bundle` -- which project files an FMU ships, the unique package it ships them
  under, the source hash and the generated slave script;
* :mod:`fmu_export.archive` -- the deterministic rewrite of a built archive;
* :mod:`fmu_export.build` -- ``build_fmu``/``build_all``, the standard FMUs and the build cache
  (``outdated``, ``ensure_built``, ``build_in_child``); ``build_fmus.py`` is its command line;
* :mod:`fmu_export.python_export_library` and ``fmu_export/c/fmi2_python_slave.c`` -- the
  FMI 2.0 export library of the pythonfmu FMUs (this project's own, in C, in place of
  pythonfmu's), compiled per FMU by the build;
* :mod:`fmu_export.native_variables`, :mod:`fmu_export.native_build`,
  :mod:`fmu_export.native_cache` and ``fmu_export/c/`` -- the native (C) FMUs, rendered from
  the same declarations.

This package imports the model packages (by name, so that inside an FMU the bundled copies are
found); they never import it. This ``__init__`` imports nothing, so an FMU can ship the package
with only the modules it needs.
"""
