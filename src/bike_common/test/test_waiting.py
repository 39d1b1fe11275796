import itertools

import pytest

from bike_common.waiting import wait_until


def test_returns_the_first_truthy_value():
    calls = itertools.count()
    assert wait_until(lambda: next(calls) >= 3 and "done", timeout=5.0, interval=0.0) == "done"


def test_times_out_naming_what():
    with pytest.raises(TimeoutError, match="the moon"):
        wait_until(lambda: False, timeout=0.01, what="the moon")


def test_condition_is_asked_once_even_without_time():
    assert wait_until(lambda: 7, timeout=0.0) == 7
