"""BalanceLoop across clock steps, in a closed loop with the sim plant (as
test_balance_fallback.py): the node clock and the state stamps are the plant's time plus an
offset that steps, the monotonic clock never does.

* sim time stepped back by 5 s (both the node clock and the stamps: a replay or a restarted
  sim): the new time base is taken at once; no zero command, no silent watchdog, no fall;
* the wall clock stepped forward by 10 s (the node clock only; the sensor stamps follow the
  plant's steady clock): after REBASE_STATES states the loop re-bases; meanwhile the IMU
  fallback balances; no zero command, no fall;
* states that stop arriving are still caught by the (monotonic) watchdog afterwards.

Without the monotonic clock (the loop before issue 16) the backward step made the bike fall
(every state refused as out of order, the stamp-based watchdog never timing out) and the
forward step left it on the IMU fallback for the rest of the ride.
"""

import math

from bike_balance.balance_loop import (
    REBASE_STATES,
    STATE_ERROR,
    STATE_FALLBACK,
    BalanceLoop,
    LoopConfig,
    StateSample,
)
from bike_balance.pid import BalancePid
from bike_model.plant import DELTA, PHI, PHI_DOT, V
from bike_model.sim_plant import SimPlant, SimPlantConfig

NS = 1_000_000_000
T_BASE = 1_700_000_000 * NS


def _ride(step_at: float, node_step_s: float, stamp_step_s: float, t_end: float = 7.0,
          states_until: float = math.inf):
    sim = SimPlant(config=SimPlantConfig(seed=4), v0=14 / 3.6)
    loop = BalanceLoop(BalancePid(), LoopConfig(state_timeout_s=0.1))
    out = {"modes": [], "max_gap": 0.0, "max_phi": 0.0}
    t, last_cmd_t = 0.0, None
    while t < t_end - 1e-9:
        t = round(t + 0.01, 6)
        stepped = t >= step_at
        node = T_BASE + int(t * NS) + (int(node_step_s * NS) if stepped else 0)
        stamp_off = int(stamp_step_s * NS) if stepped else 0
        mono = int(t * NS) + 2_000_000
        now = node + 2_000_000
        for ev in sim.advance_to(t):
            if ev.kind == "imu":
                loop.on_imu(tuple(ev.data.gyro), tuple(ev.data.accel),
                            T_BASE + int(ev.t * NS) + stamp_off, now, mono)
        cmds = []
        if t < states_until:
            s = sim.plant.state
            c = loop.on_state(StateSample(T_BASE + int(t * NS) + stamp_off, float(s[PHI]),
                                          float(s[DELTA]), float(s[PHI_DOT]), float(s[V])),
                              now, mono_ns=mono)
            cmds.append(c)
        cmds.append(loop.tick(now + 5_000_000, mono + 5_000_000))
        for c in cmds:
            if c is None:
                continue
            sim.command(steer_rate=c.steer_rate if c.enable else 0.0)
            out["modes"].append((t, c.state, c.enable))
            if last_cmd_t is not None:
                out["max_gap"] = max(out["max_gap"], t - last_cmd_t)
            last_cmd_t = t
        out["max_phi"] = max(out["max_phi"], abs(float(sim.plant.state[PHI])))
    if last_cmd_t is not None:   # a silence up to the end counts too
        out["max_gap"] = max(out["max_gap"], t - last_cmd_t)
    out["sim"], out["loop"] = sim, loop
    return out


def test_sim_time_stepped_back_is_a_new_time_base_at_once():
    r = _ride(step_at=3.0, node_step_s=-5.0, stamp_step_s=-5.0)
    assert not r["sim"].fallen
    assert all(en for _, _, en in r["modes"]), "a zero (disabled) command was sent"
    assert r["max_gap"] <= 0.011, r["max_gap"]   # never silent: a command every period
    assert r["loop"].clock_steps == 1
    assert not [m for t, m, _ in r["modes"] if t > 3.0 and m == STATE_FALLBACK]


def test_wall_clock_stepped_forward_rebases_and_the_fallback_bridges_it():
    r = _ride(step_at=3.0, node_step_s=10.0, stamp_step_s=0.0)
    assert not r["sim"].fallen and r["max_phi"] < math.radians(10.0)
    assert all(en for _, _, en in r["modes"]), "a zero (disabled) command was sent"
    assert r["loop"].clock_steps == 1
    # the states of the first REBASE_STATES - 1 periods were refused (stale on the stepped
    # node clock) and the 5th re-based: 40 ms without a used state, below the 100 ms timeout,
    # so not even the fallback was needed (it would have bridged a longer vote)
    assert r["loop"].rejected_stale == REBASE_STATES - 1
    fb = [t for t, m, _ in r["modes"] if m == STATE_FALLBACK]
    assert not fb or max(fb) - 3.0 <= 0.1 + REBASE_STATES * 0.01 + 0.02, fb[-5:]
    assert r["modes"][-1][1] != STATE_FALLBACK


def test_the_monotonic_watchdog_still_fires_after_a_step():
    """States stop at 4 s, one second after a backward step, and the IMU with them (the
    plant's IMU keeps going here, so it is the fallback first): the watchdog is not blind."""
    r = _ride(step_at=3.0, node_step_s=-5.0, stamp_step_s=-5.0, t_end=4.5, states_until=4.0)
    late = [m for t, m, _ in r["modes"] if t > 4.15]
    assert late and set(late) <= {STATE_FALLBACK, STATE_ERROR}, late
