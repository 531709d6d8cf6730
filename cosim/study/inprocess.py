"""Monolithic in-process closed loop (no FMI): controller, arm, reference in one Python loop.

Timing per period k (DESIGN.md section 2, "Discretisation and timing"): ``t_k = k h`` (computed,
never accumulated); ``u_k = ctrl.step(t_k, x(t_k), ref(t_k))``; the plant integrates
``[t_k, t_k+1]`` with ``u_k`` held. Row k of the :class:`Trajectory` holds ``x(t_k)``,
``x_d(t_k)`` and ``u_k``. The run has ``N + 1`` rows, ``k = 0..N`` with ``N = round(t_end / h)``:
at ``t_N = t_end`` the controller is stepped once more (so the last row has its ``u_N``) and the
plant is not advanced past ``t_end``.

This loop is the reference against which the FMU co-simulation is checked (same objects, same
numbers, Gauss-Seidel order controller -> plant -> reference).
"""

from __future__ import annotations

import csv
import math
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fmu_plant.arm import ArmParams, ArmSimulator, finite_float
from fmu_plant.reference import SinusoidReference

from ..engine.results import format_csv_rows
from .metrics import compute_metrics

__all__ = ["CSV_COLUMNS", "Trajectory", "run_closed_loop"]

#: Trajectory CSV columns (DESIGN.md section 3), then the extras.
CSV_COLUMNS = (
    "time",
    "q[1]", "q[2]", "dq[1]", "dq[2]",
    "q_ref[1]", "q_ref[2]",
    "e[1]", "e[2]",
    "s[1]", "s[2]",
    "u[1]", "u[2]",
    "gain_a[1]", "gain_a[2]", "gain_b[1]", "gain_b[2]",
    "sigma_min_G",
)


@dataclass
class Trajectory:
    """One closed-loop run, every control period (plain arrays, row k = sample at ``t_k``).

    Attributes
    ----------
    name : str
        Controller name.
    h : float
        Control period (s).
    time : (N,) array
        ``t_k = k h``.
    q, dq : (N, 2) arrays
        Arm state ``x(t_k)``.
    q_ref, dq_ref, ddq_ref : (N, 2) arrays
        Reference ``x_d(t_k)`` and its derivatives.
    e, s : (N, 2) arrays
        Tracking error ``q_ref - q`` and sliding surface, as computed by the controller.
    u : (N, 2) array
        Control ``u_k`` (held over ``[t_k, t_k+1]``).
    gain_a, gain_b : (N, 2) arrays
        Super-twisting gains ``[a_i, b_i]`` (FSMC: ``[mu_i, 0]``); NaN if the controller has none.
    sigma_min_G : (N,) array
        Smallest singular value of G-hat (NaN if the controller has none).
    status : str
        ``"ok"``, or ``"failed"`` when the run stopped early (a non-finite state or control, or
        an exception in a step); the arrays then hold the rows computed before the failure.
    error : str or None
        The failure's message (time and cause).
    wall_s : float
        Wall-clock time of the loop (s).
    t_end : float
        Requested end time (s).
    """

    name: str
    h: float
    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_ref: np.ndarray
    dq_ref: np.ndarray
    ddq_ref: np.ndarray
    e: np.ndarray
    s: np.ndarray
    u: np.ndarray
    gain_a: np.ndarray
    gain_b: np.ndarray
    sigma_min_G: np.ndarray
    status: str = "ok"
    error: str | None = None
    wall_s: float = 0.0
    t_end: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.time.size)

    @property
    def ok(self) -> bool:
        """True if the run reached ``t_end``."""
        return self.status == "ok"

    def table(self) -> np.ndarray:
        """The CSV columns (:data:`CSV_COLUMNS`) as an ``(N, 18)`` array."""
        return np.column_stack(
            [
                self.time, self.q, self.dq, self.q_ref, self.e, self.s, self.u,
                self.gain_a, self.gain_b, self.sigma_min_G,
            ]
        )

    def to_csv(self, path: str | Path) -> Path:
        """Write the trajectory as CSV (header :data:`CSV_COLUMNS`, full float precision)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = self.table()
        with path.open("wb") as fh:
            fh.write((",".join(CSV_COLUMNS) + "\n").encode())
            fh.write(format_csv_rows(list(data.T)))
        return path

    @classmethod
    def from_csv(cls, path: str | Path, name: str | None = None) -> Trajectory:
        """Read a CSV written by :meth:`to_csv` (``h`` from the first two rows; the reference
        derivatives are not stored and come back as NaN)."""
        path = Path(path)
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows or tuple(rows[0][: len(CSV_COLUMNS)]) != CSV_COLUMNS:
            raise ValueError(f"{path}: header must start with {list(CSV_COLUMNS)}")
        data = np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
        n = data.shape[0]
        h = float(data[1, 0] - data[0, 0]) if n > 1 else float("nan")
        nan2 = np.full((n, 2), np.nan)
        return cls(
            name=name or path.stem, h=h, time=data[:, 0], q=data[:, 1:3], dq=data[:, 3:5],
            q_ref=data[:, 5:7], dq_ref=nan2.copy(), ddq_ref=nan2.copy(), e=data[:, 7:9],
            s=data[:, 9:11], u=data[:, 11:13], gain_a=data[:, 13:15], gain_b=data[:, 15:17],
            sigma_min_G=data[:, 17], t_end=float(data[-1, 0]) if n else 0.0,
        )

    def metrics(self, ss_start: float = 5.0) -> dict[str, list[float]]:
        """:func:`cosim.metrics.compute_metrics` of this run."""
        return compute_metrics(self.time, self.e, self.u, self.h, ss_start=ss_start)


def _make_controller(controller: Any):
    """A controller from a ControllerConfig / paper name / dict, or a ready object with ``step``."""
    if hasattr(controller, "step") and callable(controller.step):
        return controller
    from fmu_controller.controllers import make_controller

    return make_controller(controller)


def _make_sensor(sensor: Any):
    """A fresh :class:`fmu_plant.sensor.Sensor` from SensorParams / Sensor (reset), or None."""
    if sensor is None:
        return None
    from fmu_plant.sensor import Sensor, SensorParams

    if isinstance(sensor, Sensor):
        sensor.reset()
        return sensor
    if isinstance(sensor, SensorParams):
        return Sensor(sensor)
    raise TypeError("sensor: expected a SensorParams, a Sensor or None")


def run_closed_loop(
    controller_config: Any,
    arm_params: ArmParams | None = None,
    reference: SinusoidReference | None = None,
    h: float = 1e-3,
    t_end: float = 20.0,
    x0: tuple[float, float, float, float] = (1.2, 0.4, 0.0, 0.0),
    substep: float | None = None,
    integrator: str = "dp5",
    sensor: Any = None,
) -> Trajectory:
    """Run the sampled-data closed loop in-process and record every period.

    Parameters
    ----------
    controller_config : ControllerConfig, str, dict or controller object
        A config (or a paper run name / config dict) for
        :func:`fmu_controller.controllers.make_controller`, or a ready controller object with
        ``step(t, x, ref) -> u`` (used as is, not reset). Optional attributes ``s``, ``e``,
        ``gains`` and ``sigma_min`` are recorded when present.
    arm_params : ArmParams, optional
        Plant parameters (default ``ArmParams()``: Lagrangian Coriolis form; the paper
        experiment uses ``ArmParams(coriolis="paper")``).
    reference : SinusoidReference, optional
        Reference generator (default: the paper's ``[sin t, cos t]``).
    h : float
        Control period (s), > 0.
    t_end : float
        End time (s), >= h; the run has ``N = round(t_end / h)`` rows, one per control period
        (row k: ``x(t_k)``, ``x_d(t_k)`` and ``u_k``, applied over ``[t_k, t_k+1]``), as a
        co-simulation master records them.
    x0 : (4,) float
        Initial arm state ``[q1, q2, q1', q2']``.
    substep : float, optional
        Largest internal step of the plant (s), > 0 (default: the integrator's).
    integrator : ``"dp5"`` (default) or ``"rk4"``
        The plant's integrator (see :class:`fmu_plant.arm.ArmSimulator`).
    sensor : SensorParams or Sensor, optional
        Measurement noise, quantisation and delay between the arm and the controller
        (:mod:`fmu_plant.sensor`; beyond the paper). The controller then reads the measurement;
        the recorded ``q``, ``dq`` and ``e = q_ref - q`` stay the *true* ones, so the metrics
        score the arm's tracking, not the sensor's; ``s`` is the controller's.

    Returns
    -------
    Trajectory
        ``status="failed"`` (with ``error``) if the run stopped early on a non-finite value or an
        exception; the arrays keep the complete rows computed before that.
    """
    hh = finite_float("h", h)
    if hh <= 0.0:
        raise ValueError(f"h must be > 0 (range (0, inf)), got {h!r}")
    te = finite_float("t_end", t_end)
    n_steps = round(te / hh)
    if n_steps < 1:
        raise ValueError(f"t_end must be >= h = {hh} (range [h, inf)), got {t_end!r}")
    if abs(n_steps * hh - te) > 1e-9 * max(1.0, te):
        raise ValueError(f"t_end must be a whole number of periods h = {hh}, got {t_end!r}")
    params = ArmParams() if arm_params is None else arm_params
    ref = SinusoidReference() if reference is None else reference
    ctrl = _make_controller(controller_config)
    sim = ArmSimulator(params, x0=x0, substep=substep, integrator=integrator)
    name = str(getattr(getattr(ctrl, "config", None), "name", type(ctrl).__name__))
    meter = _make_sensor(sensor)

    n_rows = n_steps
    fast = hasattr(ctrl, "step_values") and hasattr(ctrl, "output_values")
    has_s = hasattr(ctrl, "s") and hasattr(ctrl, "e")
    has_gains = hasattr(ctrl, "gains")
    has_sigma = hasattr(ctrl, "sigma_min")
    nan2 = [math.nan, math.nan]
    rows: list[list[float]] = []  # per period: x, ref, u, e, s, gain_a, gain_b, sigma_min

    status, error = "ok", None
    x = sim.x.tolist()
    wall0 = _time.perf_counter()
    for k in range(n_rows):
        t = k * hh
        try:
            r = ref.values(t)
            xm = x if meter is None else meter.measure(x)
            if fast:  # this project's controllers: plain lists, no array round trips
                u = ctrl.step_values(t, xm, r)
                s, e, gains, sigma = ctrl.output_values()
            else:
                u = np.asarray(ctrl.step(t, np.array(xm), np.array(r)), dtype=float).tolist()
                s = np.asarray(ctrl.s, float).tolist() if has_s else nan2
                e = (np.asarray(ctrl.e, float).tolist() if has_s
                     else [r[0] - x[0], r[1] - x[1]])
                gains = np.asarray(ctrl.gains, float).tolist() if has_gains else [nan2, nan2]
                sigma = float(ctrl.sigma_min) if has_sigma else math.nan
            if meter is not None:
                e = [r[0] - x[0], r[1] - x[1]]
            if len(u) != 2 or not (math.isfinite(u[0]) and math.isfinite(u[1])):
                raise ValueError(f"u: the control is not a finite (2,) vector: {u}")
        except Exception as exc:  # noqa: BLE001 - a failed run is recorded, not raised
            status, error = "failed", f"t={t:.6g}: controller step: {type(exc).__name__}: {exc}"
            break
        rows.append([*x, *r, *u, *e, *s, gains[0][0], gains[1][0], gains[0][1], gains[1][1],
                     sigma])
        try:
            x = list(sim.advance_values(t, hh, u))
        except Exception as exc:  # noqa: BLE001
            status, error = "failed", f"t={t:.6g}: plant advance: {type(exc).__name__}: {exc}"
            break
    wall = _time.perf_counter() - wall0

    done = len(rows)
    # columns: x (4), x_d and derivatives (6), u (2), e (2), s (2), gain_a (2), gain_b (2),
    # sigma_min (1)
    table = np.array(rows, dtype=float).reshape(done, 21)
    X, R, U, E, S = (table[:, 0:4], table[:, 4:10], table[:, 10:12], table[:, 12:14],
                     table[:, 14:16])
    GA, GB, SIG = table[:, 16:18], table[:, 18:20], table[:, 20]
    return Trajectory(
        name=name,
        h=hh,
        time=np.arange(done) * hh,
        q=X[:, :2].copy(),
        dq=X[:, 2:].copy(),
        q_ref=R[:, :2].copy(),
        dq_ref=R[:, 2:4].copy(),
        ddq_ref=R[:, 4:].copy(),
        e=E.copy(),
        s=S.copy(),
        u=U.copy(),
        gain_a=GA.copy(),
        gain_b=GB.copy(),
        sigma_min_G=SIG.copy(),
        status=status,
        error=error,
        wall_s=wall,
        t_end=te,
        meta={"coriolis": params.coriolis, "integrator": integrator, "substep": sim.substep,
              "x0": list(map(float, x0)),
              **({} if meter is None else {"sensor": meter.params.to_dict()})},
    )
