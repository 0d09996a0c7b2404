"""The ``reachlab`` command line.

Each subcommand lives in its own module of this package exposing ``register(subparsers)``, which
adds a parser and sets ``func`` (taking the parsed ``argparse.Namespace``, returning an exit code).
A ``ReachlabError`` becomes one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import sys
from typing import Any

from reachlab.errors import ReachlabError

# Subcommand modules, in the order `reachlab --help` lists them.
SUBCOMMANDS = (
    "simulate", "table", "paper", "analyze", "ioc", "design", "synth", "study", "remote",
    "reproduce",
)  # fmt: skip


def write_json(obj: Any) -> None:
    """``--json`` output: one strict JSON document (NaN refused) and a newline on stdout."""
    json.dump(obj, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one clear line, exit 2, no usage dump
        sys.stderr.write(f"reachlab: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="reachlab", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in SUBCOMMANDS:
        module_name = f"reachlab.cli.{name}"
        if importlib.util.find_spec(module_name) is not None:
            importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # the command a result's provenance records (reachlab reproduce re-runs it)
    try:
        return int(args.func(args) or 0)
    except ReachlabError as exc:
        sys.stderr.write(f"reachlab: {exc}\n")
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
