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


@pytest.mark.parametrize(("chunk_s", "fsync_s"), [(1.0, 1.0), (0.1, 1.0), (0.5, 0.25)])
def test_writer_syncs_every_closed_chunk_to_disk_within_fsync_seconds(tmp_path, monkeypatch,
                                                                     chunk_s, fsync_s):
    """Issue 25 item 7: a power loss loses at most what was closed in the last
    ``fsync_seconds``: every chunk close is followed by an ``fsync`` within that time (on an
    injected clock, with the recorder's timer tick of chunk_s / 10 up to 50 ms and its margin
    of two ticks), and short chunks are not synced more often than that."""
    import bike_bag.bagfile as bagfile

    now = {"t": 0.0}
    syncs: list[float] = []
    real_fsync = bagfile.os.fsync
    monkeypatch.setattr(bagfile.os, "fsync", lambda fd: (syncs.append(now["t"]),
                                                        real_fsync(fd)))
    tick = min(0.05, chunk_s / 10)
    w = BagWriter(tmp_path / "p.mcap", chunk_seconds=chunk_s, chunk_margin=2 * tick,
                  fsync_seconds=fsync_s, clock=lambda: now["t"])
    cid = w.add_topic("/x", "std_msgs/msg/Empty", "")
    closes: list[float] = []
    real_close = w._close_chunk
    w._close_chunk = lambda: (closes.append(now["t"]), real_close())
    step = 0.01   # 100 Hz messages, the timer on its ticks
    for i in range(1, 1001):
        now["t"] = i * step
        w.write(cid, i, b"")
        if i % round(tick / step) == 0:
            w.poll()
    w.finish()
    syncs_in_ride = [t for t in syncs if t < 10.0 - 1e-9]
    assert len(closes) >= 10 / chunk_s - 1
    for c in closes[:-1]:
        after = [t for t in syncs if t >= c - 1e-9]
        assert after and after[0] - c <= fsync_s + 1e-9, (c, after[:1])
    gaps = [b - a for a, b in zip(syncs_in_ride, syncs_in_ride[1:], strict=False)]
    assert min(gaps) >= max(fsync_s, chunk_s) - 2 * tick - 2 * step, gaps
    assert len(syncs_in_ride) <= 10 / max(fsync_s, chunk_s - 2 * tick) + 1
    assert w.sync.count == len(syncs) - 1   # plus the one in finish()
    assert w.sync.summary()["fsyncs"] == w.sync.count


def test_writer_with_fsync_off_syncs_only_at_the_end(tmp_path, monkeypatch):
    import bike_bag.bagfile as bagfile

    calls = []
    real_fsync = bagfile.os.fsync
    monkeypatch.setattr(bagfile.os, "fsync", lambda fd: (calls.append(fd), real_fsync(fd)))
    write_synthetic(tmp_path / "a.mcap", seconds=3.0, chunk_seconds=0.5)   # default: 1 s
    assert len(calls) >= 3
    calls.clear()
    now = {"t": 0.0}
    w = BagWriter(tmp_path / "b.mcap", chunk_seconds=0.5, fsync_seconds=0.0,
                  clock=lambda: now["t"])
    cid = w.add_topic("/x", "std_msgs/msg/Empty", "")
    for i in range(300):
        now["t"] = i * 0.01
        w.write(cid, i, b"")
        w.poll()
    assert w.chunks >= 5 and calls == []
    w.finish()
    assert len(calls) == 1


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


def _chunks(path):
    """``[(offset, length, message count)]`` of the chunks of a finished file (its chunk
    index, read by the mcap package's own reader)."""
    from mcap.stream_reader import breakup_chunk

    from bike_bag.salvage import _chunk_at

    with open(path, "rb") as f:
        index = make_reader(f).get_summary().chunk_indexes
    data = path.read_bytes()
    out = []
    for ci in index:
        chunk, _inner, end = _chunk_at(data, ci.chunk_start_offset)
        n = sum(1 for r in breakup_chunk(chunk) if type(r).__name__ == "Message")
        out.append((ci.chunk_start_offset, end - ci.chunk_start_offset, n))
    return out


@pytest.mark.parametrize("damage", ["payload", "length", "zeros"])
@pytest.mark.parametrize("finished", [True, False])
def test_salvage_goes_on_past_a_corrupt_chunk_in_the_middle(tmp_path, damage, finished):
    """Issue 25 item 7: one corrupt chunk in the middle of a recording loses only its own
    messages; every later chunk is recovered. The damage: bytes of the compressed payload
    flipped (the chunk's CRC fails), its length field overwritten (the record no longer
    parses: the scan must find the next chunk by itself), or the whole chunk zeroed (what a
    torn write on power loss leaves). Expected counts come from the file's own chunk index."""
    src = tmp_path / "ride.mcap"
    counts = write_synthetic(src, seconds=6.0, chunk_seconds=0.5, finish=True)
    chunks = _chunks(src)
    assert len(chunks) >= 10
    k = len(chunks) // 2
    off, length, lost = chunks[k]
    data = bytearray(src.read_bytes())
    if damage == "payload":
        for i in range(off + length // 2, off + length // 2 + 16):
            data[i] ^= 0xFF
    elif damage == "length":
        data[off + 1:off + 9] = (2**40).to_bytes(8, "little")
    else:
        data[off:off + length] = bytes(length)
    if not finished:   # and cut mid-chunk near the end, as a kill leaves it
        last_off, last_len, last_n = chunks[-2]
        data = data[:last_off + last_len // 2]
    src.write_bytes(bytes(data))
    rep = salvage(src, tmp_path / "out.mcap")
    check_file(tmp_path / "out.mcap")
    expected = sum(counts.values()) - lost
    if not finished:
        expected -= chunks[-2][2] + chunks[-1][2]
    assert rep.messages == expected == _decode_all(tmp_path / "out.mcap")
    assert not rep.source_complete and rep.damaged[0][0] == off
    assert rep.damaged[0][1] == chunks[k + 1][0]   # went on at the next chunk
    assert "1 damaged stretch" in rep.summary(), rep.summary()
    # the latest message is the last whole chunk's: nothing after the damage is lost
    assert rep.end_ns == max(scan(tmp_path / "out.mcap").last_ns.values())
    assert rep.span_s == pytest.approx(6.0 if finished else 6.0 - 1.0, abs=0.55)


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
