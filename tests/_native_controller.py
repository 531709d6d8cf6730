"""Test helpers for the native controller math (``fmu_controller/c/``) through ctypes.

:func:`build_library` renders ``controller_config.h`` for a config, compiles the controller
sources with the test-only shim ``tests/native_controller/shim.c`` into a shared library
(``gcc -O2 -funroll-loops -fPIC -Wall -Wextra -pedantic -Werror``, the FMU build's
optimisation) and :class:`NativeController` drives it:
build from a config's tunable values, step, read every output and the whole state, and copy
the state of a numpy :class:`~fmu_controller.controllers.Controller` into it.
"""

from __future__ import annotations

import ctypes
import json
import subprocess
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from fmu_controller.config import ControllerConfig
from fmu_controller.native_config import C_SOURCES, render_controller_config

__all__ = ["ROOT", "C_DIR", "CFLAGS", "build_library", "NativeController", "flat_params",
           "velocity_code",
           "slave_description", "write_model_headers", "build_model_library",
           "NativeModel"]

ROOT = Path(__file__).resolve().parents[1]
C_DIR = ROOT / "fmu_controller" / "c"
SHIM = ROOT / "tests" / "native_controller" / "shim.c"
CFLAGS = ["-std=c99", "-O2", "-funroll-loops", "-fPIC", "-Wall", "-Wextra", "-pedantic",
          "-Werror", "-ffp-contract=off"]  # the native FMU build's optimisation flags

_D = ctypes.POINTER(ctypes.c_double)


def build_library(config: ControllerConfig, folder: Path, cc: str = "gcc",
                  extra: tuple[str, ...] = ()) -> Path:
    """Compile the controller math for ``config`` plus the shim into ``folder/libctl.so``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "controller_config.h").write_text(render_controller_config(config))
    sources = [str(C_DIR / s) for s in C_SOURCES if s != "controller_model.c"] + [str(SHIM)]
    lib = folder / "libctl.so"
    cmd = [cc, *CFLAGS, *extra, "-shared", f"-I{folder}", f"-I{C_DIR}", *sources, "-lm",
           "-o", str(lib)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    return lib


def _vec(values, n: int) -> list[float]:
    v = [float(x) for x in values][:n]
    return v + [0.0] * (n - len(v))


def flat_params(c: ControllerConfig) -> list[float]:
    """The doubles of ``ControllerParams`` (controller.h) for ``c``, in field order."""
    p = c.p
    gg = [float(x) for row in c.gamma_g for x in row]
    g0 = [float(x) for row in c.g_hat0 for x in row]
    return (_vec(c.lam, p) + _vec(c.gamma_f, p) + gg + _vec(c.gamma_a, p) + _vec(c.gamma_b, p)
            + _vec(c.alpha, p) + _vec(c.beta, p) + _vec(c.mu, p) + g0
            + _vec(c.state_radius, c.n * p) + _vec(c.s_radius, p)
            + _vec(c.state_centre or (), c.n * p) + _vec(c.s_centre or (), p)
            + _vec(c.phi_values, p) + [float(c.g_floor), float(c.vel_tau),
                                       float(c.diff_lipschitz), float(c.err_tau),
                                       float(c.leakage)]
            + _vec(c.gain0_values[0], p) + _vec(c.gain0_values[1], p))


def velocity_code(c: ControllerConfig) -> int:
    """``ControllerParams.velocity`` (CTL_VELOCITY_*: the index in config.VELOCITY_SOURCES)."""
    from fmu_controller.config import VELOCITY_SOURCES

    return VELOCITY_SOURCES.index(c.velocity)


def _arr(values) -> ctypes.Array:
    a = np.ascontiguousarray(values, dtype=float)
    return (ctypes.c_double * max(a.size, 1))(*a.ravel().tolist())


class NativeController:
    """One native controller instance in a ctypes buffer (the struct has no pointers)."""

    def __init__(self, lib_path: Path, config: ControllerConfig) -> None:
        self.lib = lib = ctypes.CDLL(str(lib_path))
        self.config = config
        lay = (ctypes.c_long * 7)()
        lib.shim_layout(lay)
        self.n, self.p, self.k, self.size, self.rows, n_params, nbytes = list(lay)
        params = flat_params(config)
        if len(params) != n_params:
            raise RuntimeError(f"ControllerParams has {n_params} doubles, expected "
                               f"{len(params)}")
        self.buf = ctypes.create_string_buffer(nbytes)
        lib.shim_step.restype = ctypes.c_int
        lib.shim_step.argtypes = [ctypes.c_void_p, ctypes.c_double, _D, _D, _D]
        lib.shim_time_steps.restype = ctypes.c_int
        lib.shim_time_steps.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, _D, _D,
                                        ctypes.c_double]
        lib.shim_set_state.argtypes = [ctypes.c_void_p, _D, _D, _D, _D, _D, ctypes.c_double,
                                       ctypes.c_int, ctypes.c_void_p]
        lib.shim_init.argtypes = [ctypes.c_void_p, _D, ctypes.c_int]
        lib.shim_init(self.buf, _arr(params), velocity_code(config))
        self._fail = (ctypes.c_double * 2)()

    def reset(self) -> None:
        self.lib.shim_reset(self.buf)

    def step(self, t: float, x, ref) -> tuple[int, int, float]:
        """``(status, failure index, failure value)`` of one step."""
        st = self.lib.shim_step(self.buf, float(t), _arr(x), _arr(ref), self._fail)
        return st, int(self._fail[0]), float(self._fail[1])

    def outputs(self) -> dict[str, np.ndarray]:
        p, k = self.p, self.k
        u, s, e = (ctypes.c_double * k)(), (ctypes.c_double * p)(), (ctypes.c_double * p)()
        y = (ctypes.c_double * self.rows)()
        ga, gb = (ctypes.c_double * p)(), (ctypes.c_double * p)()
        z, sg = (ctypes.c_double * p)(), (ctypes.c_double * p)()
        sc = (ctypes.c_double * 5)()
        self.lib.shim_outputs(self.buf, u, s, e, y, ga, gb, z, sg, sc)
        th, rt = (ctypes.c_double * self.size)(), (ctypes.c_double * self.size)()
        xi, th0 = (ctypes.c_double * self.size)(), (ctypes.c_double * self.size)()
        self.lib.shim_params_out(self.buf, th, rt, xi, th0)
        out = {name: np.array(a[:]) for name, a in (("u", u), ("s", s), ("e", e), ("y", y),
                                                    ("gain_a", ga), ("gain_b", gb), ("z", z),
                                                    ("sign_s", sg), ("theta", th), ("rate", rt),
                                                    ("xi", xi), ("theta0", th0))}
        vel = (ctypes.c_double * (3 * p + self.n * p))()
        self.lib.shim_vel_out(self.buf, vel)
        out.update(t=sc[0], has_t=bool(sc[1]), sigma_min=sc[2], clipped_count=int(sc[3]),
                   steps=int(sc[4]), vel0=np.array(vel[:p]), vel1=np.array(vel[p:2 * p]),
                   x_prev=np.array(vel[2 * p:3 * p]), err_f=np.array(vel[3 * p:]))
        return out

    def copy_state_from(self, ctrl, warm: bool = True) -> None:
        """Make this controller's state that of the numpy ``ctrl`` (its KM warm start too,
        unless ``warm`` is False or it has none)."""
        mask_arg = None
        bank = ctrl.bank
        if warm and bank._mask is not None:
            flat = np.zeros(2 * self.size, dtype=np.uint8)
            m = np.asarray(bank._mask, dtype=np.uint8)
            for sys_ in bank.systems:
                sl = bank.system_slice(sys_.name)
                for r in range(sys_.n_rows):
                    off = sl.start + r * sys_.n_rules
                    mr = sys_.n_rules
                    flat[2 * off: 2 * off + mr] = m[0, off: off + mr]
                    flat[2 * off + mr: 2 * off + 2 * mr] = m[1, off: off + mr]
            self._mask_buf = (ctypes.c_ubyte * flat.size)(*flat.tolist())
            mask_arg = ctypes.cast(self._mask_buf, ctypes.c_void_p)
        vel = list(ctrl._vel0) + list(ctrl._vel1) + list(ctrl._x_prev) + list(ctrl._err_f)
        self.lib.shim_set_state(self.buf, _arr(ctrl.theta), _arr(ctrl._rate), _arr(ctrl._z),
                                _arr(ctrl._sign_s), _arr(vel),
                                0.0 if ctrl.t is None else float(ctrl.t),
                                0 if ctrl.t is None else 1, mask_arg)

    def time_steps(self, n: int, x: np.ndarray, ref: np.ndarray, h: float) -> int:
        """Run ``n`` steps in the C loop of the shim on the rows of ``x``, ``ref`` (cycled)."""
        return self.lib.shim_time_steps(self.buf, n, len(x), _arr(x), _arr(ref), h)


# --- the model file (controller_model.c) at the model.h level ------------------------------

MODEL_SHIM = ROOT / "tests" / "native_controller" / "model_shim.c"
EXPORT_C = ROOT / "fmu_export" / "c"


def _native_variables():
    """fmu_export.native_variables (the C variable table's generator)."""
    from fmu_export import native_variables

    return native_variables


def _slave_module():
    from fmu_export import fmu_slaves

    return fmu_slaves


def slave_description(name: str, toml: dict | None = None):
    """``(model description XML, interface, ControllerConfig)`` of the pythonfmu controller
    slave ``name`` (IT2AFSTC, FSTC, FSMC) or of a generic one from a parsed TOML."""
    fs = _slave_module()
    if toml is None:
        cls = getattr(fs, name)
    else:
        cls = type(name, (fs.GenericController,), {"fmu_config": json.dumps(toml)})
    slave = cls(instance_name="native-test")
    return ET.tostring(slave.to_xml()), slave.iface, slave.cfg0


def write_model_headers(name: str, folder: Path, toml: dict | None = None) -> list:
    """Write model_variables.h/.c and controller_config.h of slave ``name`` into ``folder``;
    return the variables (``fmu_export.native_variables.NativeVariable``)."""
    nv = _native_variables()
    xml, iface, cfg = slave_description(name, toml)
    variables = nv.parse_variables(xml)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "model_variables.h").write_text(nv.variables_header(variables, name, "{test}"))
    (folder / "model_variables.c").write_text(nv.variables_source(variables))
    (folder / "controller_config.h").write_text(
        render_controller_config(cfg, iface, _native_variables().index_macro))
    return variables


def build_model_library(name: str, folder: Path, toml: dict | None = None) -> tuple[Path, list]:
    """Compile controller_model.c for slave ``name`` with the model shim; return the library
    and the variables (``fmu_export.native_variables.NativeVariable``)."""
    variables = write_model_headers(name, folder, toml)
    sources = [str(C_DIR / s) for s in C_SOURCES] + [str(folder / "model_variables.c"),
                                                     str(EXPORT_C / "model_common.c"),
                                                     str(MODEL_SHIM)]
    lib = folder / "libmodel.so"
    cmd = ["gcc", *CFLAGS, "-shared", f"-I{folder}", f"-I{C_DIR}", f"-I{EXPORT_C}", *sources,
           "-lm", "-o", str(lib)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    return lib, variables


class NativeModel:
    """The value arrays and the data block of one model instance, driven through the shim."""

    def __init__(self, lib_path: Path, variables: list) -> None:
        self.lib = lib = ctypes.CDLL(str(lib_path))
        for fn in ("mshim_values_size", "mshim_data_size"):
            getattr(lib, fn).restype = ctypes.c_size_t
        lib.mshim_get_real.restype = ctypes.c_double
        lib.mshim_set_real.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double]
        lib.mshim_get_real.argtypes = [ctypes.c_void_p, ctypes.c_int]
        lib.mshim_set_string.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p]
        lib.mshim_get_integer.argtypes = [ctypes.c_void_p, ctypes.c_int]
        lib.mshim_initialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                                         ctypes.c_char_p, ctypes.c_size_t]
        lib.mshim_do_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                                      ctypes.c_double, ctypes.c_char_p, ctypes.c_size_t]
        self.index = {v.name: (v.type, v.index) for v in variables}
        self.values = ctypes.create_string_buffer(lib.mshim_values_size())
        self.data = ctypes.create_string_buffer(lib.mshim_data_size())
        self.log = ctypes.create_string_buffer(8192)
        lib.mshim_values_start(self.values)

    def set(self, name: str, x: float | str) -> None:
        type_, idx = self.index[name]
        if type_ == "String":
            assert self.lib.mshim_set_string(self.values, idx, str(x).encode()) == 0, name
            return
        assert type_ == "Real", name
        self.lib.mshim_set_real(self.values, idx, float(x))

    def get(self, name: str):
        type_, idx = self.index[name]
        if type_ == "Integer":
            return self.lib.mshim_get_integer(self.values, idx)
        return self.lib.mshim_get_real(self.values, idx)

    def initialize(self, t: float = 0.0) -> tuple[int, str]:
        st = self.lib.mshim_initialize(self.data, self.values, t, self.log, len(self.log))
        return st, self.log.value.decode()

    def do_step(self, t: float, h: float) -> tuple[int, str]:
        st = self.lib.mshim_do_step(self.data, self.values, t, h, self.log, len(self.log))
        return st, self.log.value.decode()
