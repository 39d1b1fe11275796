"""QoS metadata, chunk timing, salvage, info and the replay schedule (no rclpy)."""

from __future__ import annotations

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from bike_bag import qos
from bike_bag.bagfile import BagError, BagWriter, ChunkTimer, check_file
from bike_bag.salvage import info, salvage, scan
from bike_bag.schedule import Schedule, play, window
from bike_bag.synthetic import T0, write_synthetic


# ------------------------------------------------------------------------------------ QoS
def test_qos_yaml_round_trip_like_rosbag2():
    text = qos.profiles_to_yaml([{"history": 1, "depth": 1, "reliability": 1,
                                  "durability": 1, "liveliness": 1, "deadline": None}])
    data = yaml.safe_load(text)
    assert data == [{
        "history": "keep_last", "depth": 1, "reliability": "reliable",
        "durability": "transient_local",
        "deadline": {"sec": 2147483647, "nsec": 4294967295},
        "lifespan": {"sec": 2147483647, "nsec": 4294967295},
        "liveliness": "automatic",
        "liveliness_lease_duration": {"sec": 2147483647, "nsec": 4294967295},
        "avoid_ros_namespace_conventions": False}]
    assert qos.profiles_from_yaml(text) == [qos.normalise(data[0])]
    # older rosbag2 wrote the rmw integers
    old = "- history: 3\n  depth: 0\n  reliability: 2\n  durability: 2\n  liveliness: 1\n"
    p = qos.profiles_from_yaml(old)[0]
    assert (p["history"], p["reliability"], p["durability"]) == ("unknown", "best_effort",
                                                                 "volatile")
    assert qos.duration_from_yaml(qos.duration_to_yaml(1_500_000_000)) == 1_500_000_000
    with pytest.raises(ValueError):
        qos.normalise({"reliability": "sometimes"})


def test_subscription_policies_match_every_publisher():
    rel = {"reliability": "reliable", "durability": "volatile"}
    be = {"reliability": "best_effort", "durability": "volatile"}
    latched = {"reliability": "reliable", "durability": "transient_local", "depth": 1}
    assert qos.subscription_policies([latched]) == ("reliable", "transient_local")
    assert qos.subscription_policies([latched, rel]) == ("reliable", "volatile")
    assert qos.subscription_policies([rel, be]) == ("best_effort", "volatile")
    assert qos.subscription_policies([]) == ("reliable", "volatile")
    for offered in ([latched], [rel, be], [latched, be]):
        r, d = qos.subscription_policies(offered)
        assert all(qos.compatible(o, r, d) for o in offered)
    assert not qos.compatible(be, "reliable", "volatile")
    assert qos.replay_profile([latched])["durability"] == "transient_local"
    assert qos.replay_profile([latched])["depth"] == 1
    assert qos.replay_profile([be])["depth"] >= 100


# --------------------------------------------------------------------------------- chunks
def test_chunk_timer_closes_within_the_period():
    t = ChunkTimer(period=1.0, margin=0.1)
    assert not t.due(0.0)
    assert not t.on_message(10.0)
    assert not t.due(10.85)
    assert t.due(10.9)
    t.closed(10.9)
    assert not t.due(20.0)  # nothing open
    assert not t.on_message(20.0) and t.on_message(20.95)
    t.closed(20.95)
    assert t.max_interval() == pytest.approx(10.05)
    assert t.max_age == pytest.approx(0.95)


def test_writer_closes_a_chunk_every_chunk_seconds(tmp_path):
    counts = write_synthetic(tmp_path / "a.mcap", seconds=3.0, chunk_seconds=0.5)
    with open(tmp_path / "a.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    spans = [(c.message_start_time - T0, c.message_end_time - T0)
             for c in summary.chunk_indexes]
    assert len(spans) >= 6
    assert all(e - s <= 0.5e9 for s, e in spans)
    assert summary.statistics.message_count == sum(counts.values())
    assert {s.name for s in summary.schemas.values()} == {
        "nav_msgs/msg/Path", "bike_msgs/msg/BikeState", "sensor_msgs/msg/NavSatFix"}


def test_writer_refuses_existing_file(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"")
    with pytest.raises(BagError, match="exists"):
        BagWriter(tmp_path / "x.mcap")
    with pytest.raises(BagError, match="compression"):
        BagWriter(tmp_path / "y.mcap", compression="rar")


# -------------------------------------------------------------------------------- salvage
def _decode_all(path):
    n = 0
    with open(path, "rb") as f:
        for _s, _c, _m, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            assert decoded is not None
            n += 1
    return n


@pytest.mark.parametrize("cut", [0.35, 0.6, 0.9, 0.999])
def test_salvage_recovers_the_complete_chunks(tmp_path, cut):
    src = tmp_path / "killed.mcap"
    write_synthetic(src, seconds=4.0, chunk_seconds=0.5, finish=False)
    data = src.read_bytes()
    src.write_bytes(data[:int(len(data) * cut)])  # what a SIGKILL mid-chunk leaves
    with pytest.raises(BagError, match="truncated"):
        check_file(src)
    before = scan(src)
    assert not before.complete and before.messages > 0
    rep = salvage(src, tmp_path / "out.mcap")
    check_file(tmp_path / "out.mcap")
    assert rep.messages == before.messages == _decode_all(tmp_path / "out.mcap")
    assert not rep.source_complete
    assert "recovered" in rep.summary()
    # every chunk but the one in progress: the messages run up to within ~1 chunk of the cut
    assert rep.span_s > 4.0 * cut - 1.5
    assert rep.topics["/bike/reference_path"] == 1


def test_salvage_of_a_finished_file_keeps_everything(tmp_path):
    counts = write_synthetic(tmp_path / "ok.mcap")
    rep = salvage(tmp_path / "ok.mcap", tmp_path / "copy.mcap")
    assert rep.source_complete and rep.topics == counts
    with pytest.raises(BagError, match="exists"):
        salvage(tmp_path / "ok.mcap", tmp_path / "copy.mcap")
    (tmp_path / "junk").write_bytes(b"hello world, not mcap")
    with pytest.raises(BagError, match="not an MCAP"):
        salvage(tmp_path / "junk", tmp_path / "j.mcap")


def test_info_finished_and_unfinished(tmp_path):
    counts = write_synthetic(tmp_path / "ok.mcap", seconds=2.0)
    bi = info(tmp_path / "ok.mcap")
    assert bi.complete and bi.messages == sum(counts.values())
    assert bi.duration_s == pytest.approx(2.0)
    rates = {t.topic: t.rate_hz for t in bi.topics}
    assert rates["/bike/state"] == pytest.approx(50.0) and rates["/bike/gnss"] == (
        pytest.approx(10.0))
    assert "reliable/transient_local" in bi.text()
    write_synthetic(tmp_path / "cut.mcap", seconds=2.0, finish=False)
    bi2 = info(tmp_path / "cut.mcap")
    assert not bi2.complete and 0 < bi2.messages < bi.messages and "UNFINISHED" in bi2.text()


# ------------------------------------------------------------------------------- schedule
def test_window_and_schedule():
    w = window(T0, T0 + 10_000_000_000, start_s=2.0, duration_s=3.0)
    assert (w.start_ns - T0, w.end_ns - T0) == (2_000_000_000, 5_000_000_000)
    assert window(T0, T0 + 10**9, duration_s=5.0).end_ns == T0 + 10**9
    s = Schedule(w, rate=2.0)
    assert s.offset_s(T0 + 4_000_000_000) == pytest.approx(1.0)
    assert s.log_time_at(1.0) == T0 + 4_000_000_000
    assert s.duration_s == pytest.approx(1.5)
    with pytest.raises(ValueError):
        Schedule(w, rate=0.0)
    with pytest.raises(ValueError):
        window(T0, T0 + 1, start_s=-1)


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += max(dt, 1e-4)


@pytest.mark.parametrize("rate", [0.5, 1.0, 2.0])
def test_play_keeps_the_timing_scaled_by_rate(rate):
    clock = FakeClock()
    msgs = [("/a", T0 + i * 10_000_000, b"x") for i in range(201)]  # 100 Hz for 2 s
    out, ticks = [], []
    st = play(msgs, Schedule(window(T0, T0 + 2_000_000_000), rate),
              publish=lambda t, d: out.append(clock.t), publish_clock=ticks.append,
              clock_hz=50.0, now=clock.now, sleep=clock.sleep)
    assert st.published == 201
    assert out[-1] - out[0] == pytest.approx(2.0 / rate, abs=2e-3)
    assert st.late_max_s < 2e-3
    assert ticks == sorted(ticks) and ticks[0] == T0 and ticks[-1] == T0 + 2_000_000_000
    assert st.clock_ticks >= 50 * 2.0 / rate


def test_play_window_and_stop():
    clock = FakeClock()
    msgs = [("/a", T0 + i * 100_000_000, bytes([i])) for i in range(50)]
    got = []
    play(msgs, Schedule(window(T0, T0 + 4_900_000_000, start_s=1.0, duration_s=1.0)),
         publish=lambda t, d: got.append(d[0]), now=clock.now, sleep=clock.sleep)
    assert got == list(range(10, 21))
    got.clear()
    play(msgs, Schedule(window(T0, T0 + 4_900_000_000)), publish=lambda t, d: got.append(d),
         now=clock.now, sleep=clock.sleep, should_stop=lambda: len(got) >= 3)
    assert len(got) == 3
