"""The `fsg` command line.

Each area registers its own sub-commands from a small module exposing
``register(subparsers)``; heavy imports (torch, pybullet, onnxruntime) happen inside the
handlers, so `fsg --help` works in a runtime-only environment. A module that cannot be
imported (its extra is not installed) simply contributes no commands.

The areas are named here by module name and imported at run time: the command line is the
composition root of the cell (docs/architecture.md), and the core imports no service or tool.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

# (module, attribute) pairs; each attribute is `register(subparsers) -> None`.
COMMAND_MODULES = [
    "fsg.sim.cli",  # fsg data ...
    "fsg.train.cli",  # fsg train / eval / export
    "fsg_inference.cli",  # fsg serve
    "fsg_executor.cli",  # fsg executor run / fsg status
    "fsg_tools.handcheck",  # fsg executor hand-check
    "fsg.camera.cli",  # fsg camera run|export-replay|record|board / fsg calibrate
    "fsg_tools.bench.cli",  # fsg bench ...
    "fsg_tools.demo",  # fsg demo / fsg cell (make run)
    "fsg_tools.record",  # fsg record (MCAP recordings of a cell)
    "fsg_tools.security",  # fsg security init (a cell's credentials)
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fsg", description="Fuzzy-depth Soft Grasping cell")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError as exc:  # extra not installed, or area not built yet
            logging.getLogger(__name__).debug("commands of %s unavailable: %s", name, exc)
            continue
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    import os

    level = "DEBUG" if args.verbose else os.environ.get("FSG_LOG_LEVEL", "INFO").upper()
    logging.basicConfig(level=getattr(logging, level, logging.INFO),
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    handler = getattr(args, "func", None)
    if handler is None:
        parser.print_help()
        return 2
    result = handler(args)
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
