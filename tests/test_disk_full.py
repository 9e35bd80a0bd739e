"""A bag's disk that fills: the recording stops while the bag can still close, says why in
the bag, and the run says so at once; nothing written before the stop is lost."""

import contextlib
import errno
import json
import sys
import time
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message

from bag_support import TICK_TOPICS
from fad_analysis.bag.recorder import STOPPED_KEY, BagRecorder, SpaceGuard, qos_profile
from fad_analysis.bag.report import read_bag
from fad_msgs_py.conversions import plant_state_msg, stamp_of_ns
from fad_msgs_py.params import defaults
from fad_msgs_py.topics import PLANT_STATE, TOPICS, ros_type_name
from graph_support import ROOT, ended, isolated_env, start, stop

sys.path.insert(0, str(ROOT / "bench"))
import chaos  # noqa: E402
from chaos import fill  # noqa: E402

MiB = 1 << 20
PLANT_ONLY = {PLANT_STATE: (ros_type_name(TOPICS[PLANT_STATE]), qos_profile(5000))}


@pytest.fixture
def small_disk(tmp_path):
    """small_disk(MiB): a tmpfs of that size (bench/chaos.py's, as its disk_full kind
    uses), unmounted after the test; the test is skipped where mount is not allowed."""
    with contextlib.ExitStack() as mounted:
        def mount(mib: int) -> Path:
            try:
                return mounted.enter_context(chaos.small_disk(tmp_path / "disk", mib))
            except RuntimeError as error:
                pytest.skip(str(error))
        yield mount


def record_states(recorder: BagRecorder, count: int, first: int = 0) -> None:
    """`count` carriage states at 1 kHz from tick `first`, each with its own varying
    value (zstd cannot squeeze them to nothing)."""
    for k in range(first, first + count):
        msg = plant_state_msg(stamp_of_ns(k * 10**6), 0.2 * (k % 997) / 997, 1e-3 * k, 0.0)
        recorder.put(PLANT_STATE, k * 10**6, serialize_message(msg))


def stamps_in_rosbags(path: Path) -> list[int]:
    """The carriage stamps as rosbags' own reader sees them (not fad's)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return [timestamp for _, timestamp, _ in reader.messages()]


def test_the_recording_stops_before_the_disk_is_full_and_the_bag_closes(tmp_path):
    """A disk that runs low: the writer stops at the check that sees it, the bag is closed
    (metadata.yaml and the summary), holds every message written before and says in it
    why it ends there; what came after is counted as dropped."""
    looks = []

    def free_bytes():  # room for three checks, then less than a chunk
        looks.append(1)
        return 100 * MiB if len(looks) <= 3 else SpaceGuard.NEXT_WRITE // 4

    recorder = BagRecorder(tmp_path / "bag", PLANT_ONLY, {"fad_params": json.dumps(defaults())},
                           free_bytes=free_bytes)
    assert (tmp_path / "bag" / SpaceGuard.RESERVE_FILE).stat().st_size == \
        SpaceGuard.NEXT_WRITE + SpaceGuard.CLOSING
    record_states(recorder, 3000)
    recorder.close()
    assert recorder.stopped.startswith("the disk holding")
    assert "0.31 MiB free beside the bag's reserve, less than the 1.25 MiB its next chunk " \
           "needs: stopped 1.02 s into the recording, after 1024 messages; the bag is " \
           "closed" in recorder.stopped, recorder.stopped
    assert recorder.counts[PLANT_STATE] == 4 * SpaceGuard.CHECK_EVERY
    assert recorder.dropped[PLANT_STATE] == 3000 - 4 * SpaceGuard.CHECK_EVERY
    assert not (tmp_path / "bag" / SpaceGuard.RESERVE_FILE).exists()
    bag = read_bag(tmp_path / "bag")
    stamps = list(bag.stamps[PLANT_STATE])
    assert stamps == [k * 10**6 for k in range(1024)] == stamps_in_rosbags(tmp_path / "bag")
    assert bag.metadata["custom_data"][STOPPED_KEY] in recorder.stopped
    # the stop is the bag's one problem: no sample of the ticks before it is missing
    assert [p for p in bag.problems if "recording stopped before the run's end" in p] \
        == bag.problems and len(bag.problems) == 1, bag.problems


def test_messages_put_from_another_thread_are_written_in_order_and_late_ones_counted(
        tmp_path):
    """The writer takes what was queued in batches: what a second thread puts while it
    writes is in the bag in the order put, and a message put after the bag closed is
    counted as dropped, not lost unsaid."""
    import threading
    recorder = BagRecorder(tmp_path / "bag", PLANT_ONLY)
    feeder = threading.Thread(target=record_states, args=(recorder, 2500))
    feeder.start()
    feeder.join()
    record_states(recorder, 500, first=2500)
    recorder.close()
    record_states(recorder, 3, first=3000)
    assert recorder.counts[PLANT_STATE] == 3000
    assert recorder.dropped[PLANT_STATE] == 3
    assert stamps_in_rosbags(tmp_path / "bag") == [k * 10**6 for k in range(3000)]


def test_the_reserve_grows_with_the_bag_s_summary(tmp_path):
    recorder = BagRecorder(tmp_path / "bag", PLANT_ONLY, free_bytes=lambda: 100 * MiB)
    record_states(recorder, 30_000)
    while recorder.counts[PLANT_STATE] < 30_000:
        time.sleep(0.01)
    chunks = recorder.guard.written // SpaceGuard.CHUNK
    assert chunks >= 2, recorder.guard.written  # the messages fill chunks
    held = (tmp_path / "bag" / SpaceGuard.RESERVE_FILE).stat().st_size
    # grown at the last look at the disk, every 256 messages
    assert SpaceGuard.NEXT_WRITE + SpaceGuard.CLOSING < held <= SpaceGuard.NEXT_WRITE + \
        SpaceGuard.CLOSING + SpaceGuard.PER_CHUNK * chunks
    recorder.close()
    assert recorder.stopped == "" and not (tmp_path / "bag" / SpaceGuard.RESERVE_FILE).exists()


def test_a_disk_another_program_fills_still_gets_the_bag_closed(small_disk):
    """The reserve holds the room to close: every message the writer took is in a bag
    that rosbags reads, with its summary and metadata.yaml. The disk fills once the first
    1000 are written: filled while the writer looked at the disk, the recording stopped
    on the part-filled disk's 0.50 MiB instead (a CI run, 2026-12-25)."""
    disk = small_disk(8)
    recorder = BagRecorder(disk / "bag", PLANT_ONLY)
    record_states(recorder, 1000)
    deadline = time.monotonic() + 30.0
    while recorder.counts[PLANT_STATE] < 1000 and time.monotonic() < deadline:
        time.sleep(0.01)
    fill(disk)
    record_states(recorder, 3000, first=1000)
    recorder.close()
    assert "0.00 MiB free beside the bag's reserve" in recorder.stopped, recorder.stopped
    assert recorder.stopped.endswith("the bag is closed"), recorder.stopped
    written = recorder.counts[PLANT_STATE]
    assert written + recorder.dropped[PLANT_STATE] == 4000 and written >= 256
    assert (disk / "bag" / "metadata.yaml").is_file()
    assert stamps_in_rosbags(disk / "bag") == [k * 10**6 for k in range(written)]


def test_a_chunk_the_disk_refuses_is_written_into_the_reserve(small_disk):
    """The disk filled between two checks (here the guard is told it never fills): the
    chunk that found no room takes the reserve's, the next check stops the recording, and
    the bag still closes with every message it took."""
    disk = small_disk(8)
    recorder = BagRecorder(disk / "bag", PLANT_ONLY, free_bytes=lambda: 100 * MiB)
    fill(disk)
    record_states(recorder, 30_000)  # more than a chunk's worth
    recorder.close()
    assert recorder.stopped.startswith(
        f"the disk holding {disk / 'bag'} filled: a chunk took the room held to close "
        "the bag: stopped "), recorder.stopped
    assert recorder.stopped.endswith("the bag is closed"), recorder.stopped
    written = recorder.counts[PLANT_STATE]
    assert written + recorder.dropped[PLANT_STATE] == 30_000 and written < 30_000
    assert stamps_in_rosbags(disk / "bag") == [k * 10**6 for k in range(written)]


def test_a_write_the_disk_refuses_leaves_the_records_before_it(small_disk):
    """A write that fails even so (the program filling the disk takes the reserve too,
    as it is given back) ends the recording, said, and the report reads every record
    written before."""
    disk = small_disk(8)
    recorder = BagRecorder(disk / "bag", PLANT_ONLY, free_bytes=lambda: 100 * MiB)
    record_states(recorder, 20_000)  # some chunks written while there is room
    while recorder.counts[PLANT_STATE] < 20_000:
        time.sleep(0.01)
    fill(disk)
    stream = recorder.writer.storage.stream
    stream.on_full = lambda: (recorder.guard.release(), fill(disk))  # the filler races
    record_states(recorder, 30_000, first=20_000)  # more than a chunk: a write fails
    recorder.close()
    assert recorder.stopped == ("writing bag.mcap failed: No space left on device; the "
                                "file ends with the last record written"), recorder.stopped
    assert recorder.counts[PLANT_STATE] + recorder.dropped[PLANT_STATE] == 50_000
    bag = read_bag(disk / "bag")
    assert any("cut short or never closed" in p for p in bag.problems), bag.problems
    held = list(bag.stamps[PLANT_STATE])  # whole chunks, from the first tick on
    assert held == [k * 10**6 for k in range(len(held))] and len(held) > 1000


def test_a_disk_without_room_to_close_a_bag_refuses_to_start_one(small_disk):
    disk = small_disk(1)
    with pytest.raises(OSError) as refused:
        BagRecorder(disk / "bag", PLANT_ONLY)
    assert refused.value.errno == errno.ENOSPC
    assert "no room for the 1536 KiB a bag needs to close" in str(refused.value)
    assert not (disk / "bag").exists()


def test_a_lockstep_run_whose_disk_fills_ends_at_once_saying_so(small_disk):
    """The recording is the run's product in lockstep: the run ends (exit 1) with the
    recorder's reason, no graph node is blamed, and the bag holds the run up to the stop
    with that reason as its only problem."""
    disk = small_disk(4)
    env = isolated_env()
    runner = start("--duration", "600", "--no-analysis", "--bag", str(disk / "bag"),
                   "--json", env=env)
    try:
        err = ended(runner, 120)
    finally:
        stop(runner)
    assert runner.returncode == 1, err
    line = [x for x in err.splitlines() if x.startswith("error:")]
    assert len(line) == 1 and line[0].startswith(
        f"error: recording failed: fad_analysis: recording stopped: the disk holding "
        f"{disk / 'bag'} has "), err
    assert "reported a fault" not in err and "stalled" not in err, err
    assert err.count("recording stopped") == 1, err  # said once, not again by the check
    bag = read_bag(disk / "bag")
    assert [p for p in bag.problems if "recording stopped before the run's end" in p] \
        == bag.problems and len(bag.problems) == 1, bag.problems
    ticks = len(bag.stamps[PLANT_STATE])
    assert ticks > 1000 and all(len(bag.stamps[t]) >= ticks - 2 for t in TICK_TOPICS)
