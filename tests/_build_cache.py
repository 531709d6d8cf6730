"""One build of the project's FMUs per source state, shared by every test process.

pytest-xdist runs the suite in several worker processes; each used to build the same FMUs
(the pythonfmu ones and the native ones, about a minute of compiling per worker). Here the
first process to ask builds into a folder named after a SHA-256 of every source the build reads
(the build code, the model packages, the C sources, the examples) and of the environment (the
interpreter, numpy, pythonfmu, fmpy), under a file lock, and the others wait for it and reuse
it. A changed source or environment gives another key, hence a fresh build: the tests always
judge today's sources built where they run.
"""

from __future__ import annotations

import fcntl
import hashlib
import shutil
import sys
import tempfile
from collections.abc import Callable
from importlib import metadata
from pathlib import Path

__all__ = ["shared_build", "source_key"]

ROOT = Path(__file__).resolve().parents[1]
_SOURCES = ("build_fmus.py", "pyproject.toml", "fmu_export", "fmu_controller", "fmu_plant",
            "examples")
_SUFFIXES = {".py", ".c", ".h", ".toml"}


#: The distributions whose versions a build records or compiles against (build_info.json,
#: fmpy's FMI headers): part of the key, so a suite run in another environment (CI's second
#: run under the oldest accepted numpy) builds its own FMUs instead of reusing another's.
_DISTRIBUTIONS = ("numpy", "pythonfmu", "fmpy")


def source_key() -> str:
    """SHA-256 over the paths and bytes of every file the FMU builds read, the interpreter and
    the versions of the distributions the builds record."""
    h = hashlib.sha256()
    h.update(sys.executable.encode() + b"\0")
    for dist in _DISTRIBUTIONS:
        h.update(f"{dist}=={metadata.version(dist)}".encode() + b"\0")
    for top in _SOURCES:
        path = ROOT / top
        files = [path] if path.is_file() else sorted(
            p for p in path.rglob("*") if p.suffix in _SUFFIXES and "__pycache__" not in p.parts)
        for f in files:
            h.update(f.relative_to(ROOT).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:20]


def shared_build(kind: str, build: Callable[[Path], None]) -> Path:
    """The folder holding the build ``kind`` of today's sources: built by ``build(folder)``
    in the first process that asks (under a lock), reused by every other one."""
    base = Path(tempfile.gettempdir()) / "it2afstc-test-builds"
    base.mkdir(parents=True, exist_ok=True)
    final = base / f"{kind}-{source_key()}"
    with open(base / f"{kind}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (final / ".complete").is_file():
            shutil.rmtree(final, ignore_errors=True)
            part = Path(tempfile.mkdtemp(prefix=f"{kind}-", dir=base))
            try:
                build(part)
            except BaseException:
                shutil.rmtree(part, ignore_errors=True)
                raise
            (part / ".complete").write_text("ok\n")
            part.rename(final)
    return final
