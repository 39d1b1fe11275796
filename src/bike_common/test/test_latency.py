"""bike_common.latency: stage ages, their summary, and the per-sample trace."""

import json

import numpy as np
import pytest

from bike_common.latency import TRACE_ENV, AgeStats, merge_traces, write_trace


def test_summary_skips_the_first_samples_and_gives_percentiles():
    a = AgeStats(skip=2)
    for ms in [100.0, 100.0] + list(np.arange(1.0, 101.0)):
        a.add(ms)
    s = a.summary()
    assert s["n"] == 100 and s["max_ms"] == 100.0
    assert s["p50_ms"] == pytest.approx(50.5) and s["p99_ms"] == pytest.approx(99.01)
    assert AgeStats().summary() == {"n": 0}


def test_trace_written_only_when_asked(tmp_path, monkeypatch):
    a = AgeStats(skip=0)
    a.add(1.5, 10)
    monkeypatch.delenv(TRACE_ENV, raising=False)
    assert write_trace("n", {"s": a}) is None
    monkeypatch.setenv(TRACE_ENV, str(tmp_path / "trace"))
    path = write_trace("n", {"s": a})
    assert json.loads(path.read_text()) == {"s": {"stamp_ns": [10], "ms": [1.5]}}


def test_merge_joins_the_nodes_by_stamp(tmp_path):
    a, b, c = AgeStats(skip=0), AgeStats(skip=0), AgeStats(skip=0)
    for k in range(5):
        a.add(0.1 * k, k)
        if k != 2:                  # stamp 2 never reached node 2's first stage
            b.add(1.0 + k, k)
        c.add(2.0 + k, k)
    write_trace("one", {"x": a}, tmp_path)
    write_trace("two", {"y": b, "z": c}, tmp_path)
    m = merge_traces(tmp_path, (("a", "one", "x"), ("b", "two", "y"), ("c", "two", "z")))
    assert m["stamp_ns"].tolist() == [0, 1, 3, 4]
    assert m["b"].tolist() == [1.0, 2.0, 4.0, 5.0]
    assert m["c"][2] == 5.0
    # a node without a trace file: no common stamps
    assert len(merge_traces(tmp_path, (("a", "one", "x"), ("q", "missing", "x")))["stamp_ns"]) == 0


def test_a_truncated_trace_is_named_in_the_error(tmp_path):
    (tmp_path / "one.json").write_text('{"x": {"stamp_ns": [1, 2')
    with pytest.raises(ValueError, match="one.json"):
        merge_traces(tmp_path, (("a", "one", "x"),))


def test_an_unwritable_trace_is_reported_not_raised(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    a = AgeStats(skip=0)
    a.add(1.0, 1)
    assert write_trace("n", {"s": a}, tmp_path / "file" / "sub") is None
    assert "latency trace not written" in capsys.readouterr().err
