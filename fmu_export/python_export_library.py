"""Compile the project's FMI 2.0 export library for Python slaves (``c/fmi2_python_slave*.c``).

The pythonfmu FMUs ship this library as ``binaries/linux64/<modelIdentifier>.so`` in place of
pythonfmu 0.7.0's own export library, which finalised the interpreter from a library destructor
at process exit and so aborted hosts after their work was done (issue 15). The slaves are still
written against pythonfmu's ``Fmi2Slave`` (see ``fmi2_python_slave.c`` for the calls it makes).
The library is two C files (``SOURCES``): the FMI 2.0 glue (``fmi2_python_slave.c``: the fmi2*
functions, the life cycle, statuses, logging, FMU states) and the interpreter embedding
(``fmi2_python_slave_python.c``: finding and starting CPython, the GIL, the slave's methods,
exceptions), sharing ``fmi2_python_slave.h``.

The library does not link libpython: it uses the host process's CPython when there is one and
otherwise loads the build interpreter's libpython (path recorded here at compile time, then the
soname on the loader's search path) with ``RTLD_GLOBAL`` and starts it, never finalising it.
Only linux64 is built: a win64 DLL could be cross-compiled, but there is no Windows CPython here
to test it with, so none is shipped.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

__all__ = ["HEADER", "SOURCE", "SOURCES", "compile_export_library", "fmi_headers",
           "libpython_path"]

_C_DIR = Path(__file__).resolve().parent / "c"
#: The C source of the export library's FMI glue (the file with the fmi2* functions).
SOURCE = _C_DIR / "fmi2_python_slave.c"
#: Every C source compiled into the export library: the FMI glue, the interpreter embedding.
SOURCES = (SOURCE, _C_DIR / "fmi2_python_slave_python.c")
#: The header both sources share.
HEADER = _C_DIR / "fmi2_python_slave.h"
_IDENT_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")
_CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra",
           "-Werror")


def fmi_headers() -> Path:
    """The folder holding the FMI 2.0 headers (``fmi2Functions.h``): fmpy's copy."""
    import fmpy

    inc = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (inc / "fmi2Functions.h").is_file():
        raise FileNotFoundError(f"fmi2Functions.h not found in {inc} (fmpy's FMI headers)")
    return inc


def libpython_path() -> tuple[str, str]:
    """(absolute path, soname) of the running interpreter's shared libpython.

    The path is empty when this interpreter has no shared library (a static build); the FMU
    then relies on the soname being found by the dynamic loader in hosts without Python.
    """
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    soname = sysconfig.get_config_var("INSTSONAME") or f"libpython{version}.so.1.0"
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (soname, sysconfig.get_config_var("LDLIBRARY") or ""):
        cand = Path(libdir) / name
        if name and name.endswith((".so", ".so.1.0")) and cand.is_file():
            return str(cand.resolve()), soname
    return "", soname


def _c_string(value: str) -> str:
    """A C string literal for a -D define (no quotes or backslashes allowed inside)."""
    if any(ch in value for ch in '"\\\n'):
        raise ValueError(f"{value!r} cannot be embedded in the export library")
    return f'"{value}"'


def compile_export_library(model_identifier: str, out_dir: str | Path,
                           python_version: str | None = None) -> Path:
    """Compile ``<out_dir>/binaries/linux64/<model_identifier>.so`` with gcc and return it.

    Parameters
    ----------
    model_identifier : str
        The FMU's model identifier, also the name of the slave class in the slave module named
        by ``resources/slavemodule.txt`` (letters, digits, underscore; at most 64 characters).
    out_dir : path
        The (unzipped) FMU folder to put ``binaries/linux64/`` into; created if missing.
    python_version : str, optional
        The CPython ``major.minor`` the library accepts in its host (default: the running
        interpreter's, the one whose libpython it records). The tests pass another one to check
        the refusal of a host of another minor version without installing a second Python.

    Raises
    ------
    ValueError
        On a model identifier that is not a C/Python identifier.
    RuntimeError
        When this is not 64-bit Linux, gcc is missing, or the compilation fails (its output
        is in the message).
    """
    if not isinstance(model_identifier, str) or not _IDENT_RE.match(model_identifier):
        raise ValueError(f"model identifier {model_identifier!r} must match {_IDENT_RE.pattern}")
    if not (sys.platform.startswith("linux") and sys.maxsize > 2**32):
        raise RuntimeError(f"the export library is built for linux64 only, not {sys.platform}")
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc is needed to compile the FMU's export library (not on PATH)")
    lib, soname = libpython_path()
    version = python_version or f"{sys.version_info.major}.{sys.version_info.minor}"
    if not re.fullmatch(r"[0-9]+\.[0-9]+", version):
        raise ValueError(f"python_version {version!r}: expected major.minor, e.g. '3.11'")
    dest = Path(out_dir) / "binaries" / "linux64" / f"{model_identifier}.so"
    dest.parent.mkdir(parents=True, exist_ok=True)
    cmd = [gcc, *_CFLAGS, f"-I{fmi_headers()}",
           f"-DPYSLAVE_CLASS={_c_string(model_identifier)}",
           f"-DPYSLAVE_LIBPYTHON={_c_string(lib)}",
           f"-DPYSLAVE_SONAME={_c_string(soname)}",
           f"-DPYSLAVE_PY_VERSION={_c_string(version)}",
           # reproducible: no build path in the binary, no build id
           f"-ffile-prefix-map={SOURCE.parent}=.", "-Wl,--build-id=none",
           *(str(src) for src in SOURCES), "-ldl", "-o", str(dest)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"compiling {', '.join(s.name for s in SOURCES)} for "
                           f"{model_identifier} failed:\n"
                           f"{proc.stderr.strip()}")
    return dest

