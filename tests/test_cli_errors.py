"""Every ``bike`` subcommand answers bad input with one line on stderr and a non-zero exit,
never a traceback (issue 26 item 7), and every help shows the defaults.

The walk is over the parser itself (:func:`bike_common.cli.build_parser`): a subcommand added
without a bad-input case here fails :func:`test_every_subcommand_has_a_bad_input_case`.
Each case runs ``bike`` in a subprocess with ``BIKE_DEBUG=1``, so a handler that lets an
exception through shows its traceback (and fails) instead of the catch-all's one line.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import pytest

from bike_common.cli import DEBUG_ENV, build_parser

NOFILE = "/nonexistent/bike-test/missing"

#: per subcommand, a bad input the handler (or argparse) must refuse in one line; chosen so
#: that nothing starts a node, opens a bus or rides when it is (wrongly) accepted
BAD = {
    "env": ["extra"],
    "track import": [NOFILE + ".gpx"],
    "track info": [NOFILE + ".yaml"],
    "track record": [NOFILE + ".mcap"],
    "model closed-loop": ["--params", NOFILE + ".yaml"],
    "model eigen": ["--speeds", "x,y"],
    "model urdf": ["--params", NOFILE + ".yaml"],
    "tune-pid": ["--iterations", "-3"],
    "run": ["--track", "no-such-track"],
    "faults run": ["--fault", "bogus:1", "--at", "1"],
    "arm": ["--timeout=-1"],
    "identify steer-motor": [NOFILE + ".mcap"],
    "identify noise": [NOFILE + ".mcap"],
    "identify roll": [NOFILE + ".mcap"],
    "preflight": ["--seconds", "nan"],
    "report": [NOFILE + ".mcap"],
    "sim": ["--track", "no-such-track"],
    "experiment paper": ["--speeds", "x"],
    "experiment compare": ["--configs", NOFILE + ".yaml"],
    "campaign run": [NOFILE + ".yaml"],
    "record": ["--compression", "rar"],
    "replay": [NOFILE + ".mcap"],
    "bag info": [NOFILE + ".mcap"],
    "bag salvage": [NOFILE + ".mcap", NOFILE + "-out.mcap"],
    "can ecu": ["--interface", "no-such-interface"],
    "can dump": ["--interface", "no-such-interface"],
    "can replay": [NOFILE + ".log"],
    "can plant": ["--track", "no-such-track"],
    "bench balance": ["--duration=-1"],
    "bench mpc": ["--hp", "0"],
    "bench estimator": ["--repeats", "0"],
    "bench graph": ["--track", "no-such-track"],
    "bench can": ["--frames", "0"],
}


def _leaves(parser: argparse.ArgumentParser, path=()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield " ".join(path), parser
        return
    for name, sub in subs[0].choices.items():
        yield from _leaves(sub, (*path, name))


LEAVES = dict(_leaves(build_parser()))


def test_every_subcommand_has_a_bad_input_case():
    assert sorted(LEAVES) == sorted(BAD), (
        "subcommands without a case here: " + ", ".join(sorted(set(LEAVES) - set(BAD)))
        + "; cases of no subcommand: " + ", ".join(sorted(set(BAD) - set(LEAVES))))


def _bike(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, DEBUG_ENV: "1"}
    return subprocess.run([sys.executable, "-m", "bike_common.cli", *args],
                          capture_output=True, text=True, timeout=120, env=env)


@pytest.mark.parametrize("command", sorted(BAD))
def test_bad_input_is_one_line_and_no_traceback(command):
    out = _bike(*command.split(), *BAD[command])
    lines = out.stderr.strip().splitlines()
    assert out.returncode != 0 and "Traceback" not in out.stderr, out.stderr[-3000:]
    assert len(lines) == 1 and "error" in lines[0], out.stderr[-3000:]


@pytest.mark.parametrize("command", sorted(LEAVES))
def test_an_unknown_option_is_a_one_line_usage_error(command, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([*command.split(), "--no-such-option"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    # the option named, or what is missing before it (required arguments)
    assert len(err) == 1 and ("--no-such-option" in err[0] or "required" in err[0]), err
    assert err[0].startswith(f"bike {command}: error:"), err


def test_the_helps_show_the_defaults():
    text = LEAVES["faults run"].format_help()
    assert "(default: 14.0)" in " ".join(text.split())     # --speed-kmh
    assert "(default: None)" not in text and "(default: False)" not in text


FLOAT_OPTIONS = sorted((cmd, a.option_strings[0]) for cmd, p in LEAVES.items()
                       for a in p._actions if a.option_strings and a.type is float)


@pytest.mark.parametrize("command, option", FLOAT_OPTIONS)
def test_every_float_option_refuses_nan_and_infinity(command, option, capsys):
    assert len(FLOAT_OPTIONS) > 40   # the walk found them
    for bad in ("nan", "inf", "-inf"):
        with pytest.raises(SystemExit) as exc:
            build_parser().parse_args([*command.split(), f"{option}={bad}"])
        err = capsys.readouterr().err.strip().splitlines()
        assert exc.value.code == 2 and len(err) == 1, err
        assert f"argument {option}" in err[0] and "finite" in err[0], err
