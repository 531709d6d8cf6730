"""The one house of FMI export code: every FMU of the project, every backend.

Modules (flat, one concern each):

* :mod:`fmu_export.model_description` -- the variable table (``Var``) and the rendering of a
  complete FMI 2.0 ``modelDescription.xml`` (pure Python);
* :mod:`fmu_export.pythonfmu_adapter` -- the pythonfmu slave base (error containment, deep FMU
  state, grid timing);
* :mod:`fmu_export.bundle` -- which project files an FMU ships, the unique package it ships them
  under, the source hash and the generated slave script;
* :mod:`fmu_export.archive` -- the deterministic rewrite of a built archive;
* :mod:`fmu_export.build` -- ``build_fmu``/``build_all``, the standard FMUs and the build cache
  (``outdated``, ``ensure_built``); ``build_fmus.py`` is its command line;
* :mod:`fmu_export.python_export_library` and ``fmu_export/c/fmi2_python_slave.c`` -- the
  FMI 2.0 export library of the pythonfmu FMUs (this project's own, in C, in place of
  pythonfmu's), compiled per FMU by the build;
* :mod:`fmu_export.native_variables` and ``fmu_export/c/`` -- the native (C) FMUs' glue.

The FMU slaves themselves stay thin in the model packages (``fmu_controller.fmu_slaves``,
``fmu_plant.fmu_slaves``); the math modules never import this package. This ``__init__``
imports nothing, so an FMU can ship the package with only the modules it needs.
"""
