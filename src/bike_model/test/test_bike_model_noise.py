import math

import numpy as np
import pytest

from bike_model.noise import PaperNoise


def test_same_seed_same_sequence_and_order_independent():
    a, b = PaperNoise(5), PaperNoise(5)
    ts = np.arange(0, 3, 0.001)
    da = [a.disturbance(t) for t in ts]
    db = [b.disturbance(t) for t in ts[::-1]][::-1]
    assert da == db
    la = [a.lean_noise() for _ in range(10)]
    lb = [b.lean_noise() for _ in range(10)]
    assert la == lb
    c = PaperNoise(6)
    assert [c.disturbance(t) for t in ts[:50]] != da[:50]


def test_hold_piecewise_constant():
    n = PaperNoise(1)
    assert n.disturbance(0.0) == n.disturbance(0.0099)
    assert n.disturbance(0.0) != n.disturbance(0.0101)
    assert n.disturbance(0.02) == n.disturbance(0.029)
    assert n.disturbance(-1.0) == 0.0
    assert n(0.005) == n.disturbance(0.005)


def test_streams_independent():
    a, b = PaperNoise(9), PaperNoise(9)
    for _ in range(100):
        b.lean_noise()
    assert a.disturbance(1.23) == b.disturbance(1.23)


def test_statistics_sec_va():
    n = PaperNoise(2024)
    d = np.array([n.disturbance(k * 0.01) for k in range(40000)])
    assert d.mean() == pytest.approx(0.0, abs=0.02)
    assert d.std() == pytest.approx(0.701, rel=0.02)
    lean = np.array([n.lean_noise() for _ in range(40000)])
    assert lean.std() == pytest.approx(math.radians(10 ** -1.5), rel=0.02)
    assert math.radians(10 ** -1.5) == pytest.approx(5.519e-4, rel=1e-3)
