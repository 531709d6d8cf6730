"""Checks of an extracted FMU's identity before anything of it is loaded.

* :func:`check_fmu_names`: the names that reach a loader (``modelIdentifier``, a pythonfmu
  FMU's slave module) are plain names inside the extracted folder;
* :func:`check_guid`: the model description's GUID is the binary's;
* :data:`MAX_VARIABLES`: the largest model the master and ``cosim validate`` accept.

Used by the master (:func:`cosim.engine.master.load_model_description`) and by
:mod:`cosim.engine.validate`.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from .safe_archive import ArchiveError, check_plain_name, resolve_inside

__all__ = ["MAX_VARIABLES", "check_fmu_names", "check_guid"]

#: Largest number of model variables ``cosim validate`` and the master accept.
MAX_VARIABLES = 1_000_000

_SCRIPT_GUID = re.compile(r"""^\s*fmu_guid\s*=\s*['"]([^'"\n]{1,200})['"]\s*$""", re.M)


def check_fmu_names(unzipdir: str | os.PathLike, md: Any, label: str = "FMU") -> Path:
    """Check every name of an extracted FMU that reaches a loader; return the binary's path.

    ``modelIdentifier`` (co-simulation) must be a C identifier (FMI 2.0, section 2.2.1) and
    the shared library it names (FMI 2.0 ``binaries/linux64``, FMI 3.0 the platform tuple
    ``binaries/x86_64-linux``) must lie inside ``unzipdir``; a pythonfmu FMU's
    ``resources/slavemodule.txt`` must hold a plain module name whose script is in
    ``resources``.

    Raises
    ------
    ArchiveError
        Naming ``label``, the field and the value.
    """
    from fmpy import platform, platform_tuple, sharedLibraryExtension

    root = Path(unzipdir)
    folder = platform_tuple if str(getattr(md, "fmiVersion", "2.0")).startswith("3.") \
        else platform
    cs = getattr(md, "coSimulation", None)
    if cs is None:
        raise ArchiveError(f"{label}: no co-simulation interface")
    ident = check_plain_name(cs.modelIdentifier, f"{label}: modelIdentifier",
                             c_identifier=True)
    lib = resolve_inside(root, f"binaries/{folder}/{ident}{sharedLibraryExtension}",
                         f"{label}: binary")
    slave = root / "resources" / "slavemodule.txt"
    if slave.is_file():
        if slave.is_symlink() or slave.stat().st_size > 1000:
            raise ArchiveError(f"{label}: resources/slavemodule.txt is not a plain file of "
                               "at most 1000 bytes")
        text = slave.read_text(encoding="utf-8", errors="replace").strip()
        mod = text[:-3] if text.endswith(".py") else text
        check_plain_name(mod, f"{label}: resources/slavemodule.txt: module")
        if "." in mod or not resolve_inside(root, f"resources/{mod}.py",
                                            f"{label}: slave script").is_file():
            raise ArchiveError(f"{label}: resources/slavemodule.txt names {text!r}, but "
                               f"resources/{mod}.py is not in the FMU")
    return lib


def check_guid(unzipdir: str | os.PathLike, md: Any, label: str = "FMU") -> str | None:
    """The mismatch between the description's GUID and the binary's, or None.

    pythonfmu FMUs: the slave script named by ``resources/slavemodule.txt`` must carry the
    same ``fmu_guid`` when it carries one (this project's builds always do; other pythonfmu
    FMUs generate theirs and cannot be checked). Other FMUs: the GUID's text must appear in
    the shared library for this platform (the instantiation token a C FMU compares).
    """
    root = Path(unzipdir)
    guid = str(getattr(md, "guid", "") or "")
    slave = root / "resources" / "slavemodule.txt"
    if slave.is_file():
        text = slave.read_text(encoding="utf-8", errors="replace").strip()
        mod = text[:-3] if text.endswith(".py") else text
        script = root / "resources" / f"{mod}.py"
        if not script.is_file():
            return None
        found = _SCRIPT_GUID.findall(script.read_text(encoding="utf-8", errors="replace"))
        if found and guid not in found:
            return (f"{label}: GUID {guid!r} of modelDescription.xml differs from the slave "
                    f"script's {found[0]!r} (resources/{mod}.py)")
        return None
    try:
        lib = check_fmu_names(root, md, label)
    except ArchiveError:
        return None
    if lib.is_file() and guid and lib.stat().st_size <= 512 * 1024**2:
        if guid.encode("utf-8") not in lib.read_bytes():
            return (f"{label}: GUID {guid!r} of modelDescription.xml does not appear in "
                    f"the binary {lib.name}")
    return None
