"""The `trustmotion` command line: all argument parsing and printing lives in this package, and no library
module imports it. Library errors name the problem; the commands here name the flags.

Each concern registers its own sub-commands from a module of this package (listed in COMMAND_MODULES) with
`register(subparsers)`; handlers import heavy libraries lazily so that
`trustmotion --help` stays fast. Every user-facing failure is a TrustmotionError (or an OSError
about a file) and is printed as one line, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence

from trustmotion.runtime import keep_freed_memory  # importing the package chose the OpenMP wait policy

COMMAND = sys.argv[1] if len(sys.argv) > 1 else ""
# generation reuses its freed activation buffers instead of faulting fresh pages in per forward (batched
# generation up to 1.2x faster, batch 1 unchanged: benchmarks/RESULTS.md); MALLOC_* settings of the user win
if COMMAND in ("generate", "evaluate", "serve"):
    keep_freed_memory()

from trustmotion import __version__  # noqa: E402
from trustmotion.errors import OutputExistsError, TrustmotionError  # noqa: E402

# exit codes: 0 done; 1 a rewrite could not be made safe (`safety rewrite`); 2 bad input or a missing
# resource (one line on stderr); 3 the prompt gate refused an unsafe prompt (`generate`); 130 interrupted
EXIT_ERROR, EXIT_REFUSED = 2, 3

COMMAND_MODULES = [
    "trustmotion.cli.data",
    "trustmotion.cli.safety",
    "trustmotion.cli.text",
    "trustmotion.cli.evaluate",
    "trustmotion.cli.train",
    "trustmotion.cli.sopo",
    "trustmotion.cli.generate",
    "trustmotion.cli.edit",
    "trustmotion.cli.render",
    "trustmotion.cli.export",
    "trustmotion.cli.reward",
    "trustmotion.cli.serve",
]


def add_group(subparsers: argparse._SubParsersAction, name: str, help: str) -> argparse._SubParsersAction:
    """A command group (``trustmotion NAME SUBCOMMAND``); the bare group prints its own help."""
    group = subparsers.add_parser(name, help=help)
    group.set_defaults(group_parser=group)
    return group.add_subparsers(dest=f"{name}_command", metavar="SUBCOMMAND")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="trustmotion", description="Trustworthy text-to-motion generation."
    )
    parser.add_argument("--version", action="version", version=f"trustmotion {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a concern not yet installed must not break the others
            if exc.name != name:
                raise
            continue
        module.register(subparsers)
    return parser


def print_json(obj: object) -> None:
    """Machine-readable output for `--json` flags."""
    print(json.dumps(obj, indent=2, default=str))


def _flags(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Every option's ``dest`` -> its first flag, over all sub-commands."""
    out: dict[str, str] = {}
    for action in parser._actions:
        if action.option_strings and action.dest not in out:
            out[action.dest] = action.option_strings[0]
        for sub in (getattr(action, "choices", None) or {}).values() if isinstance(action, argparse._SubParsersAction) \
                else ():  # fmt: skip
            for dest, flag in _flags(sub).items():
                out.setdefault(dest, flag)
    return out


def _with_flag(message: str, param: str | None, parser: argparse.ArgumentParser) -> str:
    """A library message that names a setting (``param``), told in this command line's flag: a leading
    ``param`` becomes the flag ("reps must be ..." -> "--reps must be ..."), else the flag follows in brackets."""
    flag = _flags(parser).get(param) if param else None
    if flag is None:
        return message
    if message.startswith(param):
        return flag + message[len(param):]
    return f"{message} ({flag})"


def _output_hint(exc: OutputExistsError, args: argparse.Namespace) -> str:
    """What the user can do about an output in the way, in this command's flags."""
    where = "another --out" if hasattr(args, "out") else "another --json path" if hasattr(args, "json") else ""
    if exc.replaceable and hasattr(args, "overwrite"):
        return f" (pass --overwrite to replace it{', or ' + where if where else ''})"
    return f" (choose {where})" if where else ""


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command as run, for the recipes written
    handler = getattr(args, "handler", None)
    if handler is None:
        # a group without its sub-command: show that group's help
        (getattr(args, "group_parser", None) or parser).print_help()
        return 2
    try:
        result = handler(args)
    except OutputExistsError as exc:
        print(f"error: {exc}{_output_hint(exc, args)}", file=sys.stderr)
        return EXIT_ERROR
    except TrustmotionError as exc:
        from trustmotion.generation.gate import PromptRefused

        if isinstance(exc, PromptRefused):
            print(f"refused: {exc}", file=sys.stderr)
            return EXIT_REFUSED
        print(f"error: {_with_flag(str(exc), getattr(exc, 'param', None), parser)}", file=sys.stderr)
        return EXIT_ERROR
    except (FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        print(f"error: {exc.strerror or exc}: {exc.filename}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
