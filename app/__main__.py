"""python -m app: the command line.

Each subcommand lives in its own module with `register(subparsers)`, which adds its parser and
sets `func(args) -> exit code`; this file only parses and dispatches. With no subcommand it runs
the default command on the bundled default map (what `make run` does).
"""

from __future__ import annotations

import argparse
import sys

from app import eval_cli, plan_cli, run_cli, serve_cli

_MODULES = (serve_cli, plan_cli, run_cli, eval_cli)
DEFAULT_COMMAND = ["serve"]
"""`python -m app` serves the bundled default map."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m app", description="Robot-vacuum error-recovery lab"
    )
    sub = parser.add_subparsers(dest="command")
    for module in _MODULES:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv or DEFAULT_COMMAND)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
