"""bike_common.progress: the long commands' bar is drawn on a terminal only."""

from __future__ import annotations

import fcntl
import io
import os
import struct
import termios

from bike_common.progress import progress_bar


def _run(stream, monkeypatch, enabled=True):
    monkeypatch.setattr("sys.stderr", stream)
    with progress_bar(total=4, unit="run", desc="test", enabled=enabled, mininterval=0) as bar:
        for _ in range(4):
            bar.update(1)


def test_no_bar_lines_in_a_log_or_a_pipe(monkeypatch):
    log = io.StringIO()    # isatty() False: a log file, `| tee`, CI
    _run(log, monkeypatch)
    assert log.getvalue() == ""


def _read_until(master: int, marker: bytes, timeout: float = 10.0) -> bytes:
    """What the pty's master reads up to and including ``marker`` (the line discipline
    hands the bytes on in its own time: read until the marker, not once)."""
    import select
    import time

    got, end = b"", time.monotonic() + timeout
    while marker not in got:
        left = end - time.monotonic()
        assert left > 0, got
        if select.select([master], [], [], left)[0]:
            got += os.read(master, 65536)
    return got


def test_a_bar_on_a_terminal_unless_switched_off(monkeypatch):
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))   # 100 columns
    try:
        with open(slave, "w", closefd=False) as tty:
            assert tty.isatty()
            _run(tty, monkeypatch)
            tty.write("SENTINEL-1\n")
            tty.flush()
            drawn = _read_until(master, b"SENTINEL-1").decode(errors="replace")
            assert "test" in drawn and "4/4" in drawn, drawn
            _run(tty, monkeypatch, enabled=False)   # --no-progress
            tty.write("SENTINEL-2\n")
            tty.flush()
            more = _read_until(master, b"SENTINEL-2")
            # nothing between the two markers but the line ends the terminal adds
            assert more.split(b"SENTINEL-2")[0].strip(b"\r\n") == b"", more
    finally:
        os.close(master)
        os.close(slave)
