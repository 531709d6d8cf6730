"""Install the Debian packages the test suite needs (the README's test command runs this first).

    python tests/setup_system.py          # install what is missing (root, apt-get), or say how
    python tests/setup_system.py --check  # only list what is missing (exit 1 if anything)

The suite builds and runs the native FMUs on three platforms and checks them under foreign
hosts; beyond Python, pip and gcc it needs the packages of :data:`PACKAGES`. Installed
packages are left alone; missing ones are installed with ``apt-get install -y
--no-install-recommends`` (after ``apt-get update``) when this runs as root on a machine with
apt-get, and otherwise the exact command is printed and the exit status is 1, so the suite
never starts on a machine that cannot pass it. ``.ci/run`` calls this script too: the list
lives here only.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys

__all__ = ["PACKAGES", "missing_packages", "main"]

#: Debian package -> what the suite uses it for.
PACKAGES = {
    "gcc-mingw-w64-x86-64": "cross-compile the native FMUs' win64 binaries and the win64 C host",
    "wine64": "run the win64 C host on the win64 binaries",
    "valgrind": "the C host's paper loop under valgrind",
    "gcc-aarch64-linux-gnu": "cross-compile the aarch64-linux binaries and C host",
    "libc6-dev-arm64-cross": "the aarch64 C library (headers, and the runtime qemu loads)",
    "qemu-user": "run the aarch64 C host (qemu-aarch64)",
    "clang": "the libFuzzer harnesses of the native FMUs (tests/fuzz, -fsanitize=fuzzer)",
    "libclang-rt-14-dev": "clang's sanitizer and libFuzzer runtime libraries",
}


def _installed(pkg: str) -> bool:
    if shutil.which("dpkg-query") is None:
        return False
    proc = subprocess.run(["dpkg-query", "-W", "-f", "${Status}", pkg], capture_output=True,
                          text=True)
    return proc.returncode == 0 and proc.stdout.strip().endswith("installed")


def missing_packages() -> list[str]:
    """The packages of :data:`PACKAGES` that dpkg does not list as installed."""
    return [p for p in PACKAGES if not _installed(p)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only list what is missing")
    args = ap.parse_args(argv)
    missing = missing_packages()
    if not missing:
        print("setup_system: every package the suite needs is installed")
        return 0
    command = ["apt-get", "install", "-y", "-q", "--no-install-recommends", *missing]
    for p in missing:
        print(f"setup_system: missing {p} ({PACKAGES[p]})")
    can_install = os.geteuid() == 0 and shutil.which("apt-get") is not None
    if args.check or not can_install:
        print("setup_system: install them with: " + ("" if os.geteuid() == 0 else "sudo ")
              + " ".join(command), file=sys.stderr)
        return 1
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    subprocess.run(["apt-get", "update", "-q"], check=True, env=env)
    subprocess.run(command, check=True, env=env)
    still = missing_packages()
    if still:
        print(f"setup_system: still missing after apt-get: {' '.join(still)}", file=sys.stderr)
        return 1
    print(f"setup_system: installed {' '.join(missing)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
