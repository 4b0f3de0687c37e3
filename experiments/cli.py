"""The command-line conventions every ssm-* tool shares.

* Exit status: 0 pass, 1 a trial or check failed (or an internal error), 2 bad usage or
  configuration (``EXIT_*``).
* A usage or configuration error is one line on stderr, ``error: <field path>: <what is
  wrong>``, no traceback; ``--verbose`` adds the traceback.
* Long work shows a progress bar (tqdm) on stderr, so stdout stays machine-readable;
  ``--quiet`` turns it off.

A tool builds its parser with ``Parser``, loads its scenario with ``scenario_arg`` (which turns
every scenario problem into a ``UsageError``) and runs its body through ``run``.
"""

import argparse
from collections.abc import Callable
import sys
import traceback

from tqdm import tqdm

from ssm_diagram.scenario import Scenario, load_scenario, shipped_scenarios

EXIT_PASS, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
MAX_MESSAGE = 400  # characters of an error message shown


class UsageError(Exception):
    """A bad command line, scenario or input file: reported in one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """argparse with the shared options (--verbose, --quiet), defaults shown in --help, and a
    one-line ``error:`` with exit status 2 for bad usage."""

    def __init__(self, *args, epilog: str | None = None, **kwargs):
        kwargs.setdefault("formatter_class", argparse.ArgumentDefaultsHelpFormatter)
        super().__init__(*args, epilog=epilog, **kwargs)
        self.add_argument("--verbose", action="store_true",
                          help="show the traceback of an error")
        self.add_argument("--quiet", action="store_true", help="no progress bars")

    def error(self, message: str):
        sys.stderr.write(f"error: {_short(message)} (see {self.prog} --help)\n")
        raise SystemExit(EXIT_USAGE)


def scenarios_epilog() -> str:
    """The --help footer that lists the shipped scenarios."""
    return "shipped scenarios: " + ", ".join(shipped_scenarios(hardware=True))


def add_scenario_arguments(parser: argparse.ArgumentParser, default: str | None) -> None:
    """--scenario NAME|FILE and --set YAML."""
    parser.add_argument("--scenario", default=default, metavar="NAME|FILE",
                        help="a shipped scenario name or a YAML file")
    parser.add_argument("--set", dest="overrides", default=None, metavar="YAML",
                        help="YAML overrides on top of the scenario, e.g. '{ssm: {mode: dynamic}}'")


def scenario_arg(name_or_file: str | None, overrides: str | None = None) -> Scenario:
    """load_scenario, with every problem of the scenario as a UsageError."""
    try:
        return load_scenario(name_or_file, overrides)
    except (ValueError, OSError) as error:
        raise UsageError(str(error)) from error


def progress(total: float | None, description: str, *, quiet: bool = False,
             unit: str = "it") -> tqdm:
    """A progress bar with ETA on stderr (disabled with quiet)."""
    return tqdm(total=total, desc=description, unit=unit, file=sys.stderr, disable=quiet,
                dynamic_ncols=True, leave=False)


def _short(message: str) -> str:
    message = " ".join(str(message).split())
    return message if len(message) <= MAX_MESSAGE else message[:MAX_MESSAGE - 3] + "..."


def run(body: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Runs a tool's body; returns its exit status.

    A UsageError is one ``error:`` line (exit 2); any other exception is an internal error, one
    line too (exit 1). --verbose adds the traceback.
    """
    verbose = getattr(args, "verbose", False)
    try:
        return int(body(args))
    except UsageError as error:
        if verbose:
            traceback.print_exc()
        sys.stderr.write(f"error: {_short(error)}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted\n")
        return EXIT_FAIL
    except Exception as error:  # noqa: BLE001 - reported in one line, traceback on request
        if verbose:
            traceback.print_exc()
        hint = "" if verbose else " (run with --verbose for the traceback)"
        sys.stderr.write(f"error: internal error: {type(error).__name__}: {_short(error)}"
                         f"{hint}\n")
        return EXIT_FAIL
