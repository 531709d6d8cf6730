"""The pythonfmu slaves of every project FMU: one generic slave over a declaration and a stepper.

A :class:`DeclaredSlave` takes its variables from the FMU's declaration
(:func:`fmu_export.declaration.declare`: the model package's plain data) and its behaviour from
the model package's stepper (``fmu_controller.stepper``, ``fmu_plant.stepper``: initialize,
step and state over the values, no FMI); :class:`~fmu_export.pythonfmu_adapter.FmiAdapter`
does the FMI side (value references, state machine, error containment, FMU state, time
grid). The model packages never import this module; it imports them (by name, so that inside
an FMU it finds the copies bundled next to it under ``<Name>_<hash>``).

The named classes (``IT2AFSTC``, ..., ``GenericReference``) are what the build's generated
slave script subclasses (:data:`fmu_export.build.STANDARD_FMUS`).
"""

from __future__ import annotations

import importlib
import json
from typing import Any, ClassVar

from .declaration import Declaration, declare
from .model_description import LOG_CATEGORIES
from .pythonfmu_adapter import FmiAdapter

__all__ = ["FSMC", "FSTC", "IT2AFSTC", "ControllerSlave", "DeclaredSlave", "GenericController",
           "GenericReference", "IT2AFSTCrobustG", "IT2AFSTCsmooth", "IT2AFSTCsmoothnoise",
           "PlantSlave", "Reference", "Sensor", "TwoLinkArm"]

#: The package the model packages sit in: "" when installed, "<Name>_<hash>." inside an FMU.
_PREFIX = __package__.rpartition(".")[0] + "." if "." in (__package__ or "") else ""


class DeclaredSlave(FmiAdapter):
    """A pythonfmu slave of the declared FMU ``fmu_model`` of the package ``fmu_package``.

    Class attributes: ``fmu_package`` (``fmu_controller`` / ``fmu_plant``), ``fmu_model``
    (the declared model; default the class name), ``fmu_config`` (JSON of the parsed TOML of
    a generic FMU; set by the build's slave script)."""

    fmu_package: ClassVar[str | None] = None
    fmu_model: ClassVar[str | None] = None
    fmu_config: ClassVar[str | None] = None

    def __init__(self, **kwargs: Any) -> None:
        model = self.fmu_model or type(self).__name__
        config = json.loads(self.fmu_config) if self.fmu_config else None
        self.declaration: Declaration = declare(model, config, self.fmu_package, _PREFIX)
        pkg = self.fmu_package or self.declaration.model
        stepper = importlib.import_module(f"{_PREFIX}{pkg}.stepper")
        self.stepper = stepper.make_stepper(model, config)
        self.fmu_description = self.declaration.description
        self.fmu_experiment = self.declaration.experiment
        self.fmu_options = dict(self.declaration.options)
        super().__init__(**kwargs)
        self._safe_initial_outputs()

    # the model side: the stepper over self.v, with this slave as its host (times, warnings)
    def _variables(self):
        return self.declaration.variables

    def _initial_outputs(self) -> None:
        self.stepper.initial_outputs(self.v, self)

    def _initialize(self) -> None:
        self.stepper.initialize(self.v, self)

    def _step(self, t: float, h: float) -> None:
        self.stepper.step(self.v, t, h, self)

    def _model_state(self) -> Any:
        return self.stepper.get_state()

    def _restore_model_state(self, state: Any) -> None:
        self.stepper.set_state(state, self.v, self)

    def warn(self, text: str) -> None:
        """Log a warning of the model, prefixed with the FMU and instance names."""
        super().warn(f"{type(self).__name__} instance '{self.instance_name}': {text}")

    def to_xml(self, model_options: dict[str, str] | None = None):  # noqa: D102
        self.log_categories = dict(LOG_CATEGORIES)
        return self._render(model_options, units=self.declaration.units)


class ControllerSlave(DeclaredSlave):
    """A controller FMU (``fmu_controller``); ``cfg0`` and ``iface`` are its configuration
    and interface."""

    fmu_package = "fmu_controller"

    @property
    def cfg0(self):
        """The ControllerConfig the FMU is built from."""
        return self.stepper.cfg0

    @property
    def iface(self):
        """The FMU interface (``fmu_controller.declaration.Interface``)."""
        return self.stepper.iface


class PlantSlave(DeclaredSlave):
    """A plant-side FMU (``fmu_plant``)."""

    fmu_package = "fmu_plant"


class IT2AFSTC(ControllerSlave):
    """IT2-AFSTC of the paper (Table 1)."""


class FSTC(ControllerSlave):
    """Baseline FSTC (eq. 35)."""


class FSMC(ControllerSlave):
    """Baseline FSMC (eq. 34)."""


class IT2AFSTCsmooth(ControllerSlave):
    """Preset IT2-AFSTC-smooth (beyond the paper)."""


class IT2AFSTCsmoothnoise(ControllerSlave):
    """Preset IT2-AFSTC-smooth-noise (beyond the paper)."""


class IT2AFSTCrobustG(ControllerSlave):
    """Preset IT2-AFSTC-robust-G (beyond the paper)."""


class GenericController(ControllerSlave):
    """Controller of another system of the class, configured by a TOML (``fmu_config``)."""

    fmu_model = "GenericController"


class TwoLinkArm(PlantSlave):
    """The paper's two-link arm (eqs 30-32)."""


class Reference(PlantSlave):
    """The paper's sinusoidal reference."""


class Sensor(PlantSlave):
    """Measurement of the arm's state (beyond the paper)."""


class GenericReference(PlantSlave):
    """The reference of a TOML controller (``fmu_config``)."""

    fmu_model = "GenericReference"
