"""The project's single command, ``bike``.

Each package adds its subcommands through ``<package>/cli.py``, found through its entry point
in the group ``bike.cli`` (its ``setup.py``; the names order ``bike --help``), so this bottom
layer names no package above it:

- ``register(subparsers)`` adds top-level subcommands (``bike track ...``, ``bike sim ...``);
- ``register_bench(bench_subparsers)`` adds benchmarks under ``bike bench``.

Handlers are set with ``parser.set_defaults(func=handler)`` and return an exit code. Packages
that are not installed have no entry point, so ``bike --help`` lists exactly what exists.
"""

from __future__ import annotations

import argparse
import math
import sys

#: the entry-point group of the packages' subcommand modules
ENTRY_POINT_GROUP = "bike.cli"


def _cli_modules():
    """The packages' subcommand modules: their entry points (an installed workspace), else,
    run from source trees without install metadata, every ``bike_*`` package on the path
    with a ``cli`` module (by name)."""
    from importlib.metadata import entry_points

    eps = sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name)
    if eps:
        for ep in eps:
            yield ep.load()
        return
    import importlib
    import importlib.util
    import pkgutil

    names = sorted({m.name for m in pkgutil.iter_modules() if m.name.startswith("bike_")
                    and m.name != "bike_common"})
    for name in names:
        if importlib.util.find_spec(f"{name}.cli") is not None:
            yield importlib.import_module(f"{name}.cli")


def command_group(subparsers, name: str, help_: str):
    """The sub-command group of ``bike NAME``, made by the first package that asks for it
    (packages register in entry-point order, or by name from source trees), so two packages
    can add actions to one command (``bike track``: bike_model's import/info, bike_bringup's
    record)."""
    parser = subparsers.choices.get(name)
    if parser is None:
        parser = subparsers.add_parser(name, help=help_)
        parser.bike_actions = parser.add_subparsers(dest=f"{name}_cmd", metavar="ACTION")
        parser.bike_actions.required = True
    return parser.bike_actions


def _cmd_env(args: argparse.Namespace) -> int:
    import os

    from bike_common.rosenv import repo_root

    print(f"repo: {repo_root()}")
    for key in ("ROS_DOMAIN_ID", "RMW_IMPLEMENTATION", "FASTRTPS_DEFAULT_PROFILES_FILE",
                "ROS_AUTOMATIC_DISCOVERY_RANGE", "AMENT_PREFIX_PATH"):
        print(f"{key}={os.environ.get(key, '')}")
    return 0


def version_text() -> str:
    """``bike <version>``, the installed bike_* packages' versions after it (ament's, from
    each package's metadata; a source tree without install metadata: "unknown")."""
    from importlib.metadata import PackageNotFoundError, distributions, version

    try:
        own = version("bike_common")
    except PackageNotFoundError:
        own = "unknown"
    found = {(d.metadata["Name"] or "").replace("-", "_"): d.version for d in distributions()}
    others = ", ".join(f"{n} {v}" for n, v in sorted(found.items())
                       if n.startswith("bike_") and n != "bike_common")
    return f"bike {own}" + (f" ({others})" if others else "")


class _Version(argparse.Action):
    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="print the version of bike and its packages, then exit")

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit()


def finite_float(text: str) -> float:
    """argparse type: a finite float (``nan``, ``inf`` refused); ``bike``'s parsers use it
    for every ``type=float`` option."""
    value = float(text)   # ValueError: argparse's "invalid float value"
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def number_at_least(minimum: float, kind=float, strict: bool = False):
    """argparse type: a finite number of ``kind`` >= ``minimum`` (> with ``strict``)."""
    def parse(text: str):
        value = kind(text)   # ValueError: argparse's "invalid ... value"
        if not math.isfinite(value) or value < minimum or (strict and value == minimum):
            raise argparse.ArgumentTypeError(
                f"must be {'>' if strict else '>='} {minimum:g}, got {text!r}")
        return value
    parse.__name__ = kind.__name__
    return parse


class _DefaultsFormatter(argparse.HelpFormatter):
    """Each option's help ends with its default (argparse's ArgumentDefaultsHelpFormatter
    without ``(default: None)`` on options that have none, nor on flags)."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if (not action.option_strings or d is None or d is argparse.SUPPRESS
                or action.nargs == 0 or d == [] or "%(default)" in text
                or "default" in text.lower()):
            return text
        return text + " (default: %(default)s)"


class BikeArgumentParser(argparse.ArgumentParser):
    """``bike``'s parser and every subcommand's (argparse hands the class on to each
    ``add_parser``): a usage error is one line on stderr naming the command and the
    argument, exit 2, as the handlers' own errors are; each help shows the defaults."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _DefaultsFormatter)
        super().__init__(*args, **kwargs)
        # every ``type=float`` option (and its argument groups') refuses NaN and infinity
        self.register("type", float, finite_float)

    _innermost = None   # the last (sub)parser that began parsing: the command named

    def parse_known_args(self, args=None, namespace=None):
        BikeArgumentParser._innermost = self
        return super().parse_known_args(args, namespace)

    def parse_args(self, args=None, namespace=None):
        args, extras = self.parse_known_args(args, namespace)
        if extras:   # named by the subcommand that was parsing, not by ``bike``
            (BikeArgumentParser._innermost or self).error(
                "unrecognized arguments: " + " ".join(extras))
        return args

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} "
                     f"(see {self.prog} --help)\n")


#: set to 1 for a handler's traceback instead of its one-line error (bugs, not bad input)
DEBUG_ENV = "BIKE_DEBUG"


def build_parser() -> argparse.ArgumentParser:
    parser = BikeArgumentParser(
        prog="bike", description="Riderless-bicycle control stack: models, controllers, "
        "simulation, recording and the CAN bridge.")
    parser.add_argument("--version", action=_Version)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    env = sub.add_parser("env", help="show the ROS/DDS environment this shell runs with")
    env.set_defaults(func=_cmd_env)
    modules = list(_cli_modules())
    for mod in modules:
        if hasattr(mod, "register"):
            mod.register(sub)
    bench_modules = [m for m in modules if hasattr(m, "register_bench")]
    if bench_modules:
        bench = sub.add_parser("bench", help="benchmarks (medians and p99, side by side)")
        bench_sub = bench.add_subparsers(dest="bench", metavar="BENCH")
        for mod in bench_modules:
            mod.register_bench(bench_sub)
        bench.set_defaults(func=lambda a: (bench.print_help(), 2)[1])
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    import os

    try:
        return int(func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except Exception as exc:   # a handler's bug: one line, never a traceback at the user
        if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
            raise
        what = " ".join(str(exc).split()) or "(no message)"
        print(f"{parser.prog} {args.command}: error: {type(exc).__name__}: {what} (a bug "
              f"in bike, not your input: {DEBUG_ENV}=1 shows where)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
