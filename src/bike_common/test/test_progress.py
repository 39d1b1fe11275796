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


def test_a_bar_on_a_terminal_unless_switched_off(monkeypatch):
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))   # 100 columns
    try:
        with open(slave, "w", closefd=False) as tty:
            assert tty.isatty()
            _run(tty, monkeypatch)
            tty.flush()
            drawn = os.read(master, 65536).decode(errors="replace")
            assert "test" in drawn and "4/4" in drawn, drawn
            _run(tty, monkeypatch, enabled=False)   # --no-progress
            tty.flush()
            os.set_blocking(master, False)
            try:
                more = os.read(master, 65536)
            except BlockingIOError:
                more = b""
            assert more == b"", more
    finally:
        os.close(master)
        os.close(slave)
