"""The supervisor's transition table (docs/safety.md), driven with an injected clock.

Each test feeds the inputs a healthy graph produces (IMU and encoders at 100 Hz, GNSS at
10 Hz, valid states with converged covariance, MPC and balance statuses), then removes or
spoils one of them and checks the mode and the gate limits the consumers receive. Expected
values come from the defaults of :class:`SupervisorConfig` (timeouts, decelerations, rates).
"""

import math

import pytest

from bike_common.command_gate import (
    DEGRADED,
    ESTOP,
    STARTUP,
    STOPPED,
    STOPPING,
    TRACKING,
)
from bike_supervisor.supervisor import (
    BAL_ERROR,
    BAL_FALLBACK,
    BAL_OK,
    MPC_GOAL,
    MPC_SAFE_STOP,
    MPC_SOLVED,
    MPC_STANDBY,
    Supervisor,
    SupervisorConfig,
    SupervisorError,
)

DT = 0.01   # the feeder's step: the 100 Hz sensor period


class Graph:
    """A healthy graph around a Supervisor: which inputs flow is switched per name."""

    def __init__(self, cfg=None):
        self.t = 0.0
        self.sup = Supervisor(cfg, now=0.0)
        self.on = {k: True for k in ("imu", "joints", "gnss", "state", "mpc", "balance",
                                     "plant")}
        self.v = 4.0
        self.pos_std = 0.05
        self.lean_std = math.radians(0.5)
        self.mpc = MPC_SOLVED
        self.cross_track = 0.1
        self.balance = BAL_OK
        self.fallen = False
        self.valid = True
        self._k = 0

    def run(self, seconds: float):
        """Feed the inputs for ``seconds``, ticking the supervisor at 20 Hz."""
        snap = None
        for _ in range(int(round(seconds / DT))):
            self.t += DT
            self._k += 1
            s, t = self.sup, self.t
            if self.on["imu"]:
                s.on_imu(t)
            if self.on["joints"]:
                s.on_joints(t)
            if self.on["state"]:
                s.on_state(t, self.valid, self.v, self.pos_std, self.lean_std, self.fallen)
            if self.on["balance"]:
                s.on_balance_status(t, self.balance)
            if self._k % 10 == 0:
                if self.on["gnss"]:
                    s.on_gnss(t)
                if self.on["mpc"]:
                    s.on_mpc_status(t, self.mpc, self.cross_track)
                if self.on["plant"]:
                    s.on_plant_status(t, self.fallen)
            if self._k % 5 == 0:
                snap = s.tick(t)
        return snap

    def tracking(self):
        snap = self.run(2.0)
        assert snap.mode == TRACKING, snap
        return snap


def test_startup_waits_for_inputs_and_convergence():
    g = Graph()
    g.pos_std = 1.5   # not converged: GNSS not yet fused (converge_pos_std 0.5 m)
    g.mpc = MPC_STANDBY
    snap = g.run(3.0)
    assert snap.mode == STARTUP and snap.reasons == ("converging",)
    assert snap.lean_limit == 0.0 and snap.speed_limit == math.inf
    g.pos_std = 0.1
    snap = g.run(0.3)
    assert snap.mode == STARTUP   # converged for less than converge_hold_s (0.5 s)
    snap = g.run(0.4)
    assert snap.mode == TRACKING
    assert g.sup.history[-1][1:] == ("TRACKING", "converged")


def test_startup_nothing_seen_stays_in_startup_until_its_timeout():
    sup = Supervisor(SupervisorConfig(startup_timeout_s=5.0), now=0.0)
    assert sup.tick(4.9).mode == STARTUP
    assert sup.tick(5.1).mode == STOPPING
    assert sup.history[-1][2] == "startup_timeout"


def test_lean_limit_ramps_up_after_startup():
    """The MPC's first commands are bounded by a lean limit rising from 0: at
    soft_start_lean_rate (0.75 deg/s) for soft_start_s (4 s), then at lean_limit_rate
    (10 deg/s) to max_lean (pi/6)."""
    g = Graph()
    g.run(0.7)   # converged hold 0.5 s, TRACKING shortly after
    assert g.sup.mode == TRACKING
    t_enter = g.sup.t_mode
    snap = g.run(2.4)
    # (+ one 50 ms tick: the limit moves in the tick that enters TRACKING)
    assert snap.lean_limit <= math.radians(0.75) * (g.t - t_enter + 0.05) + 1e-9
    assert snap.lean_limit <= math.radians(2.0)
    snap = g.run(1.5)   # 3.9 s into TRACKING, still the soft start's rate
    assert snap.lean_limit == pytest.approx(math.radians(0.75) * (g.t - t_enter + 0.05),
                                            abs=math.radians(0.01))
    snap = g.run(3.0)
    assert snap.lean_limit == pytest.approx(math.pi / 6)


def test_gnss_lost_degrades_slows_and_recovers():
    g = Graph()
    g.tracking()
    g.on["gnss"] = False
    snap = g.run(0.6)   # gnss timeout 0.5 s
    assert snap.mode == DEGRADED and "gnss_lost" in snap.reasons
    # speed limit falls from the bike's 4 m/s at decel_degraded 0.5 m/s^2 to degraded_speed 3
    snap = g.run(1.0)
    assert 3.0 < snap.speed_limit < 4.0 - 0.4
    snap = g.run(2.0)
    assert snap.speed_limit == pytest.approx(3.0)
    assert snap.lean_limit == pytest.approx(math.radians(10.0))
    g.on["gnss"] = True
    snap = g.run(0.5)
    assert snap.mode == DEGRADED   # clear for less than recover_hold_s (1 s)
    snap = g.run(1.0)
    assert snap.mode == TRACKING and snap.speed_limit == math.inf
    assert g.sup.degraded_entries == 1


def test_gnss_lost_for_good_ends_in_a_controlled_stop():
    g = Graph()
    g.tracking()
    g.on["gnss"] = False
    g.run(0.6)
    t_degraded = g.sup.t_mode
    snap = g.run(15.0)   # degraded_max_s 15 s
    assert snap.mode == STOPPING and g.sup.history[-1][2] == "degraded_too_long"
    assert g.sup.t_mode - t_degraded == pytest.approx(15.0, abs=0.06)


@pytest.mark.parametrize("lost, reason", [("state", "state_lost"), ("imu", "imu_lost"),
                                          ("joints", "joints_lost"),
                                          ("balance", "balance_lost")])
def test_losing_a_chain_input_stops(lost, reason):
    g = Graph()
    g.tracking()
    g.on[lost] = False
    snap = g.run(0.55)   # those timeouts are 0.5 s
    assert snap.mode == STOPPING and reason in snap.reasons
    assert g.sup.history[-1][2] == reason


def test_stopping_decelerates_to_stopped():
    """STOPPING: the speed limit falls from the bike's speed at decel_stopping (1 m/s^2);
    STOPPED once the bike is slower than stopped_speed (0.3 m/s)."""
    g = Graph()
    g.tracking()
    g.pos_std = 3.0   # first DEGRADED (position_uncertain) ...
    g.run(0.1)
    assert g.sup.mode == DEGRADED
    g.on["balance"] = False   # ... then a stop reason (balance timeout 0.5 s)
    snap = g.run(0.55)
    assert snap.mode == STOPPING
    limit0 = snap.speed_limit
    snap = g.run(1.0)
    assert snap.speed_limit == pytest.approx(limit0 - 1.0, abs=0.06)
    assert snap.lean_limit < math.radians(10.0)
    snap = g.run(4.0)
    assert snap.mode == STOPPING and snap.speed_limit == 0.0   # bike still at 4 m/s here
    g.v = 0.2
    snap = g.run(0.1)
    assert snap.mode == STOPPED and snap.speed_limit == 0.0
    g.on["balance"] = True
    assert g.run(3.0).mode == STOPPED   # no way back from STOPPED


def test_stopping_without_a_state_ends_when_the_limit_reaches_0():
    g = Graph()
    g.tracking()
    g.on["state"] = False   # the estimator died at 4 m/s: the speed is not known any more
    snap = g.run(2.0)
    # (STOPPING at the first 20 Hz tick after the 0.5 s timeout: 0.55 s)
    assert snap.mode == STOPPING and snap.speed_limit == pytest.approx(2.55, abs=0.06)
    snap = g.run(2.65)   # 4 m/s at 1 m/s^2 from 0.55 s on: 0 at ~4.55 s, STOPPED a tick later
    assert snap.mode == STOPPED and g.sup.history[-1][2] == "stopped"


def test_mpc_lost_stops_mpc_safe_stop_degrades_and_mpc_goal_stops():
    g = Graph()
    g.tracking()
    g.on["mpc"] = False   # nothing tracks the path any more (mpc timeout 0.5 s)
    snap = g.run(0.6)
    assert snap.mode == STOPPING and "mpc_lost" in snap.reasons
    g = Graph()
    g.tracking()
    g.mpc = MPC_SAFE_STOP   # solver failures: the MPC itself rides upright and slower
    assert g.run(0.2).mode == DEGRADED
    g.mpc = MPC_GOAL
    snap = g.run(0.2)
    assert snap.mode == STOPPING and "goal" in snap.reasons


def test_estimator_covariance():
    g = Graph()
    g.tracking()
    g.pos_std = 3.0   # > degraded_pos_std 2 m
    assert g.run(0.1).mode == DEGRADED
    g.pos_std = 0.1
    g.lean_std = math.radians(6.0)   # > stop_lean_std 5 deg
    snap = g.run(0.1)
    assert snap.mode == STOPPING and "lean_uncertain" in snap.reasons


def test_balance_error_stops_and_a_low_rate_degrades():
    g = Graph()
    g.tracking()
    g.balance = BAL_ERROR
    assert g.run(0.1).mode == STOPPING
    g = Graph()
    g.tracking()
    # IMU at 33 Hz (< 0.5 x 100 Hz) but never older than its timeout
    g.on["imu"] = False
    for _ in range(100):
        g.run(0.03)
        g.sup.on_imu(g.t)
    assert g.sup.mode == DEGRADED and "imu_rate_low" in g.sup.reasons


def test_node_errors_on_diagnostics_estimator_degrades_bridge_stops():
    """An estimator at ERROR (e.g. an encoder lost) degrades the ride; the bridge at ERROR is
    in SAFE_STOP (steer disabled, drive stopped): a stop reason. Other nodes do not count."""
    g = Graph()
    g.tracking()
    g.sup.on_diagnostic("recorder", 2)
    assert g.run(0.1).mode == TRACKING
    g.sup.on_diagnostic("estimator_node", 2)
    snap = g.run(0.1)
    assert snap.mode == DEGRADED and "estimator_node_error" in snap.reasons
    g.sup.on_diagnostic("can_bridge_node", 2)
    snap = g.run(0.15)   # held for diag_stop_hold_s (0.1 s) at the 20 Hz ticks
    assert snap.mode == STOPPING and "can_bridge_node_error" in snap.reasons


def test_a_bridge_error_that_clears_within_the_hold_does_not_end_the_ride():
    """The bridge's steer watchdog trips on a 50-100 ms gap of the balance commands and clears
    at the next one (an ERROR then an OK on /diagnostics): it answered the gap itself (drive
    stopped, back on the next command), the ride goes on. One that holds 0.1 s stops it."""
    g = Graph()
    g.tracking()
    for _ in range(5):               # five trips of 60 ms, 1 s apart
        g.sup.on_diagnostic("can_bridge_node", 2)
        g.run(0.06)
        g.sup.on_diagnostic("can_bridge_node", 0)
        assert g.run(0.94).mode == TRACKING, g.sup.reasons
    g.sup.on_diagnostic("can_bridge_node", 2)
    assert g.run(0.05).mode == TRACKING
    snap = g.run(0.1)
    assert snap.mode == STOPPING and "can_bridge_node_error" in snap.reasons


def test_fall_is_an_estop_released_only_by_the_operator():
    g = Graph()
    g.tracking()
    g.fallen = True
    snap = g.run(0.1)
    assert snap.mode == ESTOP and snap.speed_limit == 0.0 and snap.lean_limit == 0.0
    g.fallen = False
    assert g.run(2.0).mode == ESTOP   # latched although the inputs are fine again
    g.sup.plant_fallen = False
    assert g.sup.release_estop() is True
    assert g.sup.mode == STOPPED and g.sup.history[-1][2] == "operator_release"


def test_estop_request_and_release_refused_while_fatal():
    g = Graph()
    g.tracking()
    g.sup.request_estop()
    assert g.run(0.1).mode == ESTOP
    g.fallen = True
    g.run(0.1)
    assert g.sup.release_estop() is False   # the bike lies on the ground
    assert g.sup.mode == ESTOP


def test_bad_inputs_are_counted_not_fatal():
    g = Graph()
    g.tracking()
    assert g.sup.on_state(g.t, True, math.nan, 0.1, 0.01) is False
    g.sup.on_mpc_status(g.t, 42)
    g.sup.on_balance_status(g.t, 9)
    assert g.sup.rejected_inputs == 3
    assert g.run(0.5).mode == TRACKING


def test_clock_steps_of_the_ros_clock_do_not_matter():
    """The node gives the core time.monotonic() at arrival, never message stamps: a state
    whose stamp jumps (sim time backwards, a wall-clock step) is just a state. What the core
    sees is arrival times; a monotonic gap, however, is a real gap."""
    g = Graph()
    g.tracking()
    # a host stall of 400 ms (every input late, below every timeout: 0.5 s)
    g.t += 0.4
    assert g.run(0.5).mode == TRACKING
    # a 600 ms stall of every input: a real loss of the chain
    g.t += 0.6
    g.sup.tick(g.t)
    assert g.sup.mode == STOPPING


def test_startup_rides_out_a_stall_but_not_a_lost_node():
    """In STARTUP a stop reason must hold startup_stop_hold_s (1 s): a 0.9 s state gap at
    start-up (balance on its fallback) is no stop; a state gone for good is."""
    g = Graph()
    g.pos_std = 1.5   # not converged: stays in STARTUP
    g.run(1.0)
    g.on["state"] = False
    snap = g.run(0.9)
    assert snap.mode == STARTUP and "state_lost" in snap.reasons
    g.on["state"] = True
    assert g.run(0.5).mode == STARTUP
    g.on["state"] = False
    snap = g.run(1.6)   # 0.5 s timeout + 1 s hold
    assert snap.mode == STOPPING and g.sup.history[-1][2] == "state_lost"


def test_config_refuses_bad_values():
    with pytest.raises(SupervisorError):
        SupervisorConfig(decel_stopping=0.0)
    with pytest.raises(SupervisorError):
        SupervisorConfig(degraded_lean=1.0, max_lean=0.5)
    with pytest.raises(SupervisorError):
        SupervisorConfig(timeouts={"imu": 0.1})
    with pytest.raises(SupervisorError):
        SupervisorConfig(converge_pos_std=math.nan)


# ---------------------------------------------------------------- the reasons of issue 25
def test_balance_on_its_fallback_for_half_a_second_stops():
    """A fallback of 0.3 s (a host stall the IMU loop rode out) leaves the ride alone; one of
    0.5 s (fallback_max_s) ends it: the estimate is gone, the bike on its last-resort loop."""
    g = Graph()
    g.tracking()
    g.balance = BAL_FALLBACK
    assert g.run(0.3).mode == TRACKING
    g.balance = BAL_OK
    assert g.run(1.0).mode == TRACKING
    g.balance = BAL_FALLBACK
    assert g.run(0.45).mode == TRACKING
    snap = g.run(0.1)
    assert snap.mode == STOPPING and "balance_fallback" in snap.reasons


def test_the_plant_or_bridge_status_lost_stops():
    g = Graph()
    g.tracking()
    g.on["plant"] = False
    assert g.run(0.45).mode == TRACKING       # its timeout (0.5 s) from the last status
    snap = g.run(0.2)
    assert snap.mode == STOPPING and snap.reasons[0] == "plant_lost"


def test_two_metres_off_the_path_degrades_and_back_on_it_recovers():
    g = Graph()
    g.tracking()
    g.cross_track = -2.5
    snap = g.run(0.2)
    assert snap.mode == DEGRADED and "off_path" in snap.reasons
    g.cross_track = 1.5
    assert g.run(1.2).mode == TRACKING        # recover_hold_s (1 s) without a reason


@pytest.mark.parametrize("consumer", ["balance", "mpc", "plant"])
def test_a_consumer_refusing_inputs_is_reported_and_changes_no_mode(consumer):
    """Issue 25 item 3: a node that publishes NaN is noticed where its consumers refuse it
    (BalanceStatus ``rejected_nan``, MpcStatus ``rejected_states``, PlantStatus
    ``commands_refused``): the advisory reason ``<consumer>_refusing`` while a count rose in
    the last ``refusal_hold_s`` (1 s), with its onset kept; the mode stays TRACKING (the
    consumers ride it out on their fallbacks). The first count is the baseline; a restarted
    consumer's lower count is a new baseline, not a refusal."""
    g = Graph()
    g.sup.on_refusals(g.t, consumer, 7)          # refused before: the baseline
    g.tracking()
    g.sup.on_refusals(g.t, consumer, 7)
    assert g.run(0.5).reasons == ()
    t_rise = g.t
    g.sup.on_refusals(g.t, consumer, 12)         # five more
    snap = g.run(0.1)
    assert snap.mode == TRACKING and snap.reasons == (f"{consumer}_refusing",)
    snap = g.run(0.8)                            # 0.9 s after the rise: still refusing
    assert snap.mode == TRACKING and f"{consumer}_refusing" in snap.reasons
    snap = g.run(0.3)
    assert snap.mode == TRACKING and snap.reasons == ()
    assert g.sup.advisory_history == [(pytest.approx(t_rise + 0.05, abs=0.051),
                                       f"{consumer}_refusing")]
    g.sup.on_refusals(g.t, consumer, 0)          # restarted: a new baseline
    assert g.run(0.2).reasons == ()
    with pytest.raises(SupervisorError, match="unknown consumer"):
        g.sup.on_refusals(g.t, "viz", 1)


def test_overspeed_by_ten_percent_for_half_a_second_stops():
    g = Graph(SupervisorConfig(max_speed=4.0))
    g.v = 3.9
    g.tracking()
    g.v = 4.3                                 # 7.5 % over: allowed
    assert g.run(1.0).mode == TRACKING
    g.v = 4.5                                 # 12.5 % over, for 0.4 s: not yet
    assert g.run(0.4).mode == TRACKING
    assert g.run(0.2).mode == STOPPING and g.sup.history[-1][2] == "overspeed"


def test_a_late_mpc_is_reported_and_changes_no_mode():
    """Its status 2 periods overdue (0.3 s old at 10 Hz): ``mpc_late`` in the status; at its
    timeout (0.5 s) ``mpc_lost`` stops the ride."""
    g = Graph()
    g.tracking()
    g.on["mpc"] = False
    snap = g.run(0.35)
    assert snap.mode == TRACKING and "mpc_late" in snap.reasons, snap
    snap = g.run(0.3)
    assert snap.mode == STOPPING and snap.reasons[0] == "mpc_lost"


def test_the_recorder_at_error_is_reported_and_changes_no_mode():
    g = Graph()
    g.tracking()
    g.sup.on_diagnostic("recorder", 2, g.t)
    snap = g.run(2.0)
    assert snap.mode == TRACKING and "recorder_error" in snap.reasons
    g.sup.on_diagnostic("recorder", 0, g.t)
    assert "recorder_error" not in g.run(0.1).reasons


def test_diagnostics_that_stop_coming_degrade_and_no_longer_count():
    """A watched node's diagnostics silent for diag_timeout_s (5 s): DEGRADED; its last
    ERROR does not stop the ride for ever (the bridge's, a stop reason while fresh)."""
    g = Graph()
    g.tracking()
    g.sup.on_diagnostic("estimator_node", 0, g.t)
    assert g.run(4.9).mode == TRACKING
    snap = g.run(0.2)
    assert snap.mode == DEGRADED and "estimator_node_diagnostics_stale" in snap.reasons
    g.sup.on_diagnostic("estimator_node", 0, g.t)   # back
    assert g.run(1.2).mode == TRACKING
    g = Graph()
    g.tracking()
    g.sup.on_diagnostic("recorder", 2, g.t)          # advisory: its staleness too
    snap = g.run(5.2)
    assert snap.mode == TRACKING and "recorder_diagnostics_stale" in snap.reasons
    assert "recorder_error" not in snap.reasons       # an aged ERROR no longer counts


def test_with_require_arm_the_ride_starts_only_at_the_operators_arm():
    """Issue 25 item 2: STARTUP -> TRACKING needs the arm; a stop disarms; from STOPPED an arm
    starts a new ride; every arm counts (arm_seq: the consumers' latches end only at a newer
    one, bike_common.command_gate)."""
    g = Graph(SupervisorConfig(require_arm=True))
    snap = g.run(2.0)
    assert snap.mode == STARTUP and snap.reasons == ("waiting_for_arm",) and snap.arm_seq == 0
    ok, what = g.sup.arm(g.t)
    assert ok and "TRACKING once ready" in what
    snap = g.run(0.1)
    assert snap.mode == TRACKING and snap.arm_seq == 1
    assert g.sup.arm(g.t) == (False, "not armed: already armed (TRACKING)")
    g.on["balance"] = False
    snap = g.run(0.6)
    assert snap.mode == STOPPING and not g.sup.armed
    assert g.sup.arm(g.t) == (False, "not armed: still STOPPING")
    g.v = 0.1
    assert g.run(0.2).mode == STOPPED
    g.on["balance"] = True
    assert g.run(2.0).mode == STOPPED          # no way back without the operator
    assert g.sup.arm(g.t)[0]
    snap = g.run(0.1)
    assert snap.mode == STARTUP and snap.arm_seq == 2
    snap = g.run(1.0)                           # converged again for converge_hold_s
    assert snap.mode == TRACKING
    assert [h[1:] for h in g.sup.history[-2:]] == [("STARTUP", "armed"),
                                                   ("TRACKING", "converged")]


def test_without_require_arm_the_start_is_as_before_and_estop_refuses_an_arm():
    g = Graph()
    assert g.tracking().mode == TRACKING and g.sup.arm_seq == 0
    g.fallen = True
    assert g.run(0.1).mode == ESTOP
    assert g.sup.arm(g.t) == (False, "not armed: in ESTOP: release it first")
