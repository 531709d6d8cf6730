"""Build the project's FMI 2.0 co-simulation FMUs with pythonfmu.

Usage::

    python build_fmus.py [--out DIR]     # IT2AFSTC, FSTC, FSMC, TwoLinkArm, Reference
    python build_fmus.py --only TwoLinkArm Reference     # a subset
    python build_fmus.py --config FILE.toml --name NAME  # controller for another system
                                                         # and its NAMEReference.fmu

Each FMU ships the project code it needs under a package name no other FMU uses
(``resources/<Name>_<hash>/fmu_export`` and ``.../fmu_controller`` or ``.../fmu_plant``;
pythonfmu FMUs share the host's interpreter and ``sys.modules``), a slave script with a unique
module name, and pythonfmu's own pure-Python package (pythonfmu's builder embeds it), so the
only runtime dependency is numpy. Builds are reproducible: the GUID and the package name derive
from a hash of the sources, the modelDescription carries no timestamp, and the archive is
rewritten with sorted entries, fixed timestamps and ZIP_DEFLATED compression.

This script is the command line only; the build lives in :mod:`fmu_export.build` (and its
bundling and archive modules), whose names it re-exports.
"""

from __future__ import annotations

import argparse
import sys

from fmu_export.build import (
    STANDARD_FMUS,
    build_all,
    build_config_fmus,
    build_fmu,
    ensure_built,
    load_toml,
    outdated,
    recorded_source_hash,
    source_hash,
)

__all__ = ["STANDARD_FMUS", "build_all", "build_config_fmus", "build_fmu", "ensure_built",
           "load_toml", "main", "outdated", "recorded_source_hash", "source_hash"]


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="dist", help="output folder (default: dist/)")
    ap.add_argument("--only", nargs="+", choices=sorted(STANDARD_FMUS),
                    help="build only these standard FMUs")
    ap.add_argument("--config", help="TOML file of a controller for another system of the class")
    ap.add_argument("--name", help="FMU name for --config (default: [fmu] name in the TOML)")
    ap.add_argument("--no-reference", action="store_true",
                    help="with --config: build the controller only (not NAMEReference.fmu)")
    ap.add_argument("--native", action="store_true", help="native C FMUs instead (FMI 2.0 in "
                    "DIR/native/, FMI 3.0 in DIR/native-fmi3/; fmu_export/native_build.py)")
    ap.add_argument("--fmi", default="2", help="with --native: FMI version 2, 3 or 2,3")
    ap.add_argument("--platforms", default=None, metavar="P,P,...",
                    help="with --native: the platforms to compile, all required (linux64, win64, "
                         "aarch64-linux; default: those whose compilers are present, naming "
                         "each one left out)")
    args = ap.parse_args(argv)
    try:
        if args.config:  # the one reader: a bad TOML is refused naming the file and the key
            from fmu_controller.toml_config import load_controller_toml

            load_controller_toml(args.config)
        if args.native:
            from fmu_export.native_build import main_native

            paths = main_native(args.out, args.only, args.fmi, args.config, args.name,
                                reference=not args.no_reference, platforms=args.platforms)
        elif args.platforms is not None:
            ap.error("--platforms goes with --native (the pythonfmu build is linux64)")
        elif args.config:
            config = load_toml(args.config)
            name = args.name or config.get("fmu", {}).get("name")
            if not name:
                ap.error("--config needs --name (or [fmu] name = ... in the TOML)")
            paths = build_config_fmus(name, args.out, config, reference=not args.no_reference)
        else:
            paths = build_all(args.out, args.only)
    except (ValueError, KeyError, TypeError, OSError, RuntimeError) as exc:
        print(f"build_fmus.py: error: {exc}", file=sys.stderr)
        return 2
    for p in paths:
        print(f"{p}  ({p.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
