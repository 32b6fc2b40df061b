"""Small files that would take gigabytes or hours, bytes nobody checked, and hostile NPZ members
(issues 24 and 25): each hostile file is made by tests/hostile.py as the test runs (the bombs are
compressed as they are made, never whole in memory, and never committed), and the exit code and the
one line are asserted. A bomb runs in a subprocess under RLIMIT_AS = 1 GiB, so that taking the
memory it asks for fails the test instead of the machine."""

from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES
from hostile import McapPlan, mcap_file, mirrorkit, npz_member, ros1_bomb, ros1_nsec, ros2_bag

from mirrorkit.core.errors import InputError
from mirrorkit.io import bounds

MIB = 1 << 20
NEXUS = FIXTURES / "hand_nexus.csv"

LIMITED = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
from mirrorkit.cli.main import main
sys.argv = ["mirrorkit", *sys.argv[1:]]
main()
"""


def limited(*args: str | Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """The command line in a subprocess whose address space is capped at 1 GiB."""
    return subprocess.run(
        [sys.executable, "-c", LIMITED, *map(str, args)], capture_output=True, text=True, timeout=timeout
    )


def one_line(done: subprocess.CompletedProcess[str], code: int, *fragments: str) -> str:
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == code, done.stderr[-3000:]
    assert len(lines) == 1 and lines[0].startswith("mirrorkit: error: "), done.stderr[-3000:]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


# --- compression bombs: bounded per chunk and per file ---------------------------------------------

BOMBS = {
    # one zstd chunk of 300 MiB (the bound of a chunk is 256 MiB)
    "mcap-zstd-big-chunk": lambda p: mcap_file(p, McapPlan(padding=300 * MIB)),
    # three lz4 chunks of 40 MiB each: 120 MiB from a file of ~0.5 MB (64 MiB + 64x the file)
    "mcap-lz4-many-chunks": lambda p: mcap_file(p, McapPlan(compression="lz4", chunks=3, padding=40 * MIB)),
    # a zstd chunk declaring 200 kB that holds 100 MiB (the frame carries no content size)
    "mcap-zstd-lying": lambda p: mcap_file(p, McapPlan(padding=100 * MIB, declare=200_000)),
    # the same in lz4 without any index: read record by record
    "mcap-lz4-lying-unindexed": lambda p: mcap_file(
        p, McapPlan(compression="lz4", padding=100 * MIB, declare=200_000, indexes=False, statistics=False)
    ),
    # the chunk of the ROS 1 fixture followed by 100 MiB in bz2 (a file of ~30 kB)
    "ros1-bz2-chunk": lambda p: ros1_bomb(p, "bz2", padding=100 * MIB),
    # a ROS 1 lz4 chunk declaring 70 kB that holds 100 MiB
    "ros1-lz4-lying": lambda p: ros1_bomb(p, "lz4", padding=100 * MIB, declare=70_000),
    # an NPZ member deflated from 300 MiB of zeros
    "npz-member": lambda p: npz_member(p, inflate=300 * MIB),
    # ROS 2 bags whose MCAP storage rosbags reads (its decompressors inflate what a chunk holds)
    "ros2mcap-zstd-big-chunk": lambda p: ros2_bag(p, McapPlan(padding=300 * MIB)),
    "ros2mcap-lz4-many-chunks": lambda p: ros2_bag(
        p, McapPlan(compression="lz4", chunks=3, padding=40 * MIB)
    ),
    "ros2mcap-zstd-lying": lambda p: ros2_bag(p, McapPlan(padding=100 * MIB, declare=200_000)),
    "ros2mcap-lz4-lying-unindexed": lambda p: ros2_bag(
        p, McapPlan(compression="lz4", padding=100 * MIB, declare=200_000, indexes=False, statistics=False)
    ),
}
SUFFIX = {"mcap": ".mcap", "ros1": ".bag", "npz": ".npz", "ros2mcap": ""}
REFUSAL = {
    "mcap-zstd-big-chunk": "beyond the 256 MiB a chunk may inflate to",
    "mcap-lz4-many-chunks": "its chunks inflate to more than",
    "mcap-zstd-lying": "a zstd chunk inflates to more than the 200,000 bytes its header declares",
    "mcap-lz4-lying-unindexed": "a lz4 chunk inflates to more than the 200,000 bytes its header declares",
    "ros1-bz2-chunk": "its chunks inflate to more than",
    "ros1-lz4-lying": "a lz4 chunk inflates to more than the 70,000 bytes its header declares",
    "npz-member": "beyond the 256 MiB a member may inflate to",
    "ros2mcap-zstd-big-chunk": "bag.mcap:chunk at byte 817: a chunk declares 314,5",
    "ros2mcap-lz4-many-chunks": "bag.mcap:chunk at byte ",
    "ros2mcap-zstd-lying": "bag.mcap:chunk at byte 817: a zstd chunk inflates to more than the 200,000 bytes",
    "ros2mcap-lz4-lying-unindexed": "bag.mcap:chunk at byte 817: a lz4 chunk inflates to more than the 200,0",
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(BOMBS))
def test_a_compression_bomb_is_refused_before_it_inflates(tmp_path: Path, name: str) -> None:
    bomb = BOMBS[name](tmp_path / f"bomb{SUFFIX[name.split('-')[0]]}")
    assert sum(p.stat().st_size for p in [bomb, *(bomb.iterdir() if bomb.is_dir() else ())]) < 2 * MIB
    began = time.monotonic()
    one_line(limited("info", bomb), 3, REFUSAL[name], "a compression bomb or a damaged file")
    assert time.monotonic() - began < 60


def test_every_command_meets_the_bound_not_only_info(tmp_path: Path) -> None:
    bomb = mcap_file(tmp_path / "bomb.mcap", McapPlan(chunks=2, padding=200 * MIB))
    out = tmp_path / "x.csv"
    one_line(limited("upsample", bomb, "-o", out, "-q"), 3, "its chunks inflate to more than")
    assert not out.exists()


@pytest.mark.parametrize(
    "make",
    [
        lambda p: mcap_file(p / "z.mcap", McapPlan(chunks=4, padding=4 * MIB)),
        lambda p: mcap_file(p / "l.mcap", McapPlan(compression="lz4", chunks=4, padding=4 * MIB)),
        lambda p: mcap_file(
            p / "n.mcap", McapPlan(compression="", chunks=3, indexes=False, statistics=False)
        ),
        lambda p: ros1_bomb(p / "b.bag", "bz2", padding=2 * MIB),
        lambda p: ros1_bomb(p / "l.bag", "lz4"),
        lambda p: ros2_bag(p / "z2", McapPlan(chunks=4, padding=4 * MIB)),
        lambda p: ros2_bag(p / "l2", McapPlan(compression="lz4", chunks=4, indexes=False, statistics=False)),
    ],
)
def test_compressed_logs_within_the_bounds_read_as_before(tmp_path: Path, make: object) -> None:
    log = make(tmp_path)  # type: ignore[operator]
    out = mirrorkit("info", log, "--json")
    assert out.code == 0, out.stderr
    expected = 255 if log.suffix == ".bag" else 200
    assert json.loads(out.stdout)["samples"] == expected


def test_a_zstd_chunk_is_one_frame() -> None:
    """zstd's own decompress inflates every frame of the data (rosbags' for a ROS 2 bag's MCAP):
    frames after the first one, whose size the chunk declares, are refused, not inflated."""
    import zstandard

    one = zstandard.compress(b"a" * 1000)
    assert bounds.decompress("zstd", one, 1000) == b"a" * 1000
    assert bounds.decompress("zstd", one + zstandard.compress(b"b" * 1000), 1000) is None
    streamed = zstandard.ZstdCompressor(write_content_size=False).compress(b"a" * 1000)
    assert bounds.decompress("zstd", streamed + streamed, 1000) is None
    assert bounds.decompress("zstd", streamed, 1000) == b"a" * 1000


def test_the_bound_of_a_file_grows_with_it_up_to_the_cap() -> None:
    assert bounds.total_limit(0) == 64 * MIB
    assert bounds.total_limit(10 * MIB) == 64 * MIB + 640 * MIB
    assert bounds.total_limit(1 << 40) == 2 << 30
    # The real logs of shared/realdata inflate 8:1 at most (zstd ROS 2 messages): far inside.
    assert bounds.INFLATE_RATIO > 8


@pytest.mark.parametrize(
    ("compression", "pack"),
    [
        ("zstd", lambda b: __import__("zstandard").ZstdCompressor().compress(b)),
        ("lz4", lambda b: __import__("lz4.frame").frame.compress(b)),
        ("bz2", lambda b: __import__("bz2").compress(b)),
        ("", lambda b: b),
    ],
)
def test_inflating_gives_the_bytes_or_refuses_beyond_the_declared_size(
    compression: str, pack: object
) -> None:
    rng = np.random.default_rng(7)
    data = rng.integers(0, 4, 300_000, dtype=np.uint8).tobytes()
    blob = pack(data)  # type: ignore[operator]
    budget = bounds.Inflation("x", len(blob))
    assert budget.inflate(1, compression, blob, len(data), "chunk") == data
    with pytest.raises(InputError, match="inflates to"):
        bounds.Inflation("x", len(blob)).inflate(1, compression, blob, len(data) - 1, "chunk")


# --- a small MCAP of many channels without statistics (22.9 GB before) -----------------------------


def test_many_channels_without_statistics_are_counted_without_inflating(tmp_path: Path) -> None:
    log = mcap_file(
        tmp_path / "many.mcap",
        McapPlan(compression="", channels=3000, messages=2, statistics=False, padding=200_000),
    )
    assert log.stat().st_size < 2 * MIB
    line = one_line(limited("info", log), 3, "3000 pose streams found: /hand0, /hand1", "and 2980 more")
    assert "/hand20," not in line and len(line) < 600
    done = limited("info", log, "--topic", "/hand7", "--json")
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout)["samples"] == 2


# --- bytes nobody checked: MCAP chunk CRCs, ROS stamps (issue 25) -------------------------------------


def test_a_damaged_byte_in_an_mcap_chunk_fails_its_crc_naming_the_chunk(tmp_path: Path) -> None:
    good = mcap_file(tmp_path / "good.mcap", McapPlan(compression=""))
    assert mirrorkit("info", good).code == 0
    bad = mcap_file(tmp_path / "bad.mcap", McapPlan(compression="", tamper=True))
    assert good.read_bytes() != bad.read_bytes()
    mirrorkit("info", bad).error(3, "bad.mcap:chunk at byte ", "do not match its CRC-32")
    # A flipped byte read record by record (no index) is caught the same way.
    unindexed = mcap_file(tmp_path / "u.mcap", McapPlan(compression="", tamper=True, indexes=False))
    mirrorkit("info", unindexed).error(3, "u.mcap:chunk at byte ", "do not match its CRC-32")


@pytest.mark.parametrize(("nsec", "code"), [(1_000_000_000, 3), (4_294_967_295, 3), (999_999_999, 0)])
def test_ros1_stamp_nanoseconds_must_be_below_a_second(tmp_path: Path, nsec: int, code: int) -> None:
    bag = ros1_nsec(tmp_path / "n.bag", nsec)
    out = mirrorkit("info", bag)
    if code == 0:
        assert out.code == 0, out.stderr
    else:
        out.error(3, "/vicon/hand/pose message 3", f"header stamp nsec = {nsec:,} is not below 1,000,000,000")


# --- NPZ: declared shapes, nested meta --------------------------------------------------------------


def test_an_npz_declaring_a_shape_of_1e15_is_refused_before_allocating(tmp_path: Path) -> None:
    npz = npz_member(tmp_path / "shape.npz", shape=(10**15,))
    mirrorkit("info", npz).error(3, "shape.npz:t_ns", "declares shape (1000000000000000,)", "holds 0 bytes")


def _ros2_mcap_bag(tmp_path: Path) -> tuple[Path, Path, bytearray, int]:
    """A copy of the fixture ROS 2 bag with MCAP storage: the bag folder, its storage file, the
    storage's bytes and the offset of its first Chunk record (opcode 0x06)."""
    bag = tmp_path / "bag"
    shutil.copytree(FIXTURES / "hand_ros2_mcap", bag)
    storage = bag / "hand_ros2_mcap.mcap"
    data = bytearray(storage.read_bytes())
    at = 8  # after the magic: records of opcode (1 byte) and length (8)
    while data[at] != 0x06:
        at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
    return bag, storage, data, at


def test_a_ros2_bag_whose_chunk_claims_exabytes_of_records_is_bad_input(tmp_path: Path) -> None:
    """Found by the 10,000-case fuzz: the length of a chunk's records (inside the chunk record, which
    mcap's record_size_limit does not see) set to ~2^63 made the MCAP-storage check allocate it:
    MemoryError, exit 4. The storage is now read through a file that never reads past its end."""
    bag, storage, data, at = _ros2_mcap_bag(tmp_path)
    # opcode, length, start and end times, uncompressed size, CRC, compression "" (4), records' length
    data[at + 45 : at + 49] = b"\xff\xff\xff\x7f"
    storage.write_bytes(bytes(data))
    done = limited("info", bag)
    one_line(done, 3, "hand_ros2_mcap.mcap:chunk at byte")


@pytest.mark.parametrize("member", ["t_ns", "q"])
def test_an_npz_member_whose_deflate_stream_is_damaged_is_bad_input(tmp_path: Path, member: str) -> None:
    """Found by the 10,000-case fuzz: a deflated member whose compressed bytes do not inflate
    (zlib.error) was exit 4, "internal error: Error -3 while decompressing data"."""
    import zipfile

    out = tmp_path / "x.npz"
    assert mirrorkit("upsample", NEXUS, "--subject", "Hand", "-o", out, "-q").code == 0
    with np.load(out) as z:
        arrays = dict(z)
    packed = tmp_path / "packed.npz"
    np.savez_compressed(packed, **arrays)
    data = bytearray(packed.read_bytes())
    with zipfile.ZipFile(packed) as z:
        info = z.getinfo(f"{member}.npy")
    # The member's data starts after its local header (30 bytes, its name and extra field).
    name_len, extra_len = (
        int.from_bytes(data[info.header_offset + 26 : info.header_offset + 28], "little"),
        int(int.from_bytes(data[info.header_offset + 28 : info.header_offset + 30], "little")),
    )
    start = info.header_offset + 30 + name_len + extra_len
    data[start : start + 8] = b"\xff" * 8  # an invalid deflate block header
    damaged = tmp_path / "damaged.npz"
    damaged.write_bytes(bytes(data))
    mirrorkit("info", damaged).error(3, "damaged.npz", "cannot read the NPZ")


def test_an_npz_whose_meta_nests_deeply_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "x.npz"
    assert mirrorkit("upsample", NEXUS, "--subject", "Hand", "-o", out, "-q").code == 0
    with np.load(out) as z:
        arrays = dict(z)
    deep = tmp_path / "deep.npz"
    np.savez(deep, **{**arrays, "meta": np.array("[" * 100_000 + "]" * 100_000)})
    mirrorkit("info", deep).error(3, "deep.npz:meta", "nested deeper than 32 levels")
    np.savez(deep, **{**arrays, "meta": np.array("[" * 20 + "]" * 20)})
    assert mirrorkit("info", deep).code == 0


# --- timings that would need more samples or substeps than the bounds allow -------------------------


def command_csv(path: Path, step_ns: int, rows: int = 150) -> Path:
    lines = ["t_ns,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz"]
    lines += [
        f"{1_000_000_000 + k * step_ns},{0.4 + 1e-5 * k},0,0.5,1,0,0,0,0,0,0,0,0,0" for k in range(rows)
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    ("step_ns", "words"), [(1, "steps by 1 ns"), (100_000_000_000, "steps by 100,000,000,000 ns")]
)
@pytest.mark.parametrize("command", ["verify-limits", "render"])
def test_a_command_csv_off_the_rates_mirrorkit_writes_is_refused_at_once(
    tmp_path: Path, step_ns: int, words: str, command: str
) -> None:
    log = command_csv(tmp_path / "c.csv", step_ns)
    out = ["-o", str(tmp_path / "x.rrd")] if command == "render" else []
    began = time.monotonic()
    mirrorkit(command, log, *out, "-q", "--no-advice" if command != "render" else "-q").error(
        3, "c.csv:line 3", words, "10,000 ns to 1,000,000,000 ns"
    )
    assert time.monotonic() - began < 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.csv"]


def test_a_command_csv_at_the_edges_of_the_rates_is_read(tmp_path: Path) -> None:
    for step_ns in (10_000, 1_000_000_000):
        out = mirrorkit("info", command_csv(tmp_path / f"c{step_ns}.csv", step_ns, rows=20), "--json")
        assert out.code == 0, out.stderr


def test_stiff_impedance_gains_are_refused_not_integrated_for_hours(tmp_path: Path) -> None:
    config = tmp_path / "stiff.toml"
    gains = ", ".join(["1e9"] * 7)
    config.write_text(f"[dynamics]\nstiffness = [{gains}]\ndamping = [{gains}]\n")
    began = time.monotonic()
    mirrorkit("verify-limits", NEXUS, "--subject", "Hand", "--config", config, "-q", "--no-advice").error(
        3, "too stiff for the arm's inertia", "more than 100", "lower [dynamics] stiffness"
    )
    assert time.monotonic() - began < 60


# --- files: outputs never into a bag; --skip-existing sees the log itself --------------------------


def test_an_out_dir_that_resolves_into_a_bag_is_refused(tmp_path: Path) -> None:
    """The bag's storage is a link to the file given as LOG: the bag folder is not among the
    inputs by name, yet it is the input; no output may go into it (nor into any bag)."""
    bag, store = tmp_path / "bag", tmp_path / "store"
    shutil.copytree(FIXTURES / "hand_ros2_mcap", bag)
    store.mkdir()
    storage = store / "hand_ros2_mcap.mcap"
    (bag / storage.name).rename(storage)
    (bag / storage.name).symlink_to(storage)
    (tmp_path / "link").symlink_to(bag)
    before = sorted(p.name for p in bag.iterdir())
    for out in (["--out-dir", bag], ["--out-dir", bag / "sub"], ["--report", tmp_path / "link" / "r.json"]):
        run = mirrorkit("verify-limits", storage, *out, "-q", "--no-advice")
        line = run.error(3, "inside the ROS 2 bag folder")
        assert str(bag) in line
    assert sorted(p.name for p in bag.iterdir()) == before


def test_plots_into_a_bag_are_refused_before_the_run_and_leave_nothing(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(FIXTURES / "hand_ros2_mcap", bag)
    before = sorted(p.name for p in bag.iterdir())
    began = time.monotonic()
    run = mirrorkit("verify-limits", bag, "--plots", bag / "plots", "-q")
    run.error(3, "bag/plots", "inside the input folder")
    assert time.monotonic() - began < 5  # before the run (it takes ~10 s)
    assert sorted(p.name for p in bag.iterdir()) == before


@pytest.mark.parametrize("place", ["/proc/mirrorkit-plots", "/sys/mirrorkit-plots"])
def test_plots_where_nothing_can_be_written_are_exit_3(tmp_path: Path, place: str) -> None:
    run = mirrorkit("verify-limits", NEXUS, "--subject", "Hand", "--plots", place, "-q")
    run.error(3, place, "cannot write")


def test_skip_existing_runs_a_log_again_when_the_log_itself_changed(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(FIXTURES / "hand_tracker.csv", logs / "a.csv")
    shutil.copy(FIXTURES / "hand_odom.mcap", logs / "b.mcap")
    out = tmp_path / "out"
    demo = FIXTURES / "demo.toml"
    args = ("verify-limits", logs, "--out-dir", out, "-j", "1", "--no-advice", "--config", demo)
    assert mirrorkit(*args).code == 0
    again = mirrorkit(*args, "--skip-existing")
    assert again.code == 0 and "(2 skipped: outputs there)" in again.stderr, again.stderr
    (logs / "a.csv").write_text("Objects\n100\nnot a log any more\n")  # replaced by a failing one
    changed = mirrorkit(*args, "--skip-existing")
    assert "(1 skipped: outputs there)" in changed.stderr, changed.stderr
    assert changed.code == 3
    rows = {Path(r["log"]).name: r for r in json.loads((out / "summary.json").read_text())["logs"]}
    assert rows["a.csv"]["verdict"] == "error" and rows["b.mcap"]["verdict"] == "passed", rows


# --- signals ---------------------------------------------------------------------------------------


def _spawned_workers(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                found.append(int(child))
    return found


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux's /proc")
def test_ctrl_c_while_the_workers_start_prints_no_traceback(tmp_path: Path) -> None:
    """Ctrl-C to the process group the moment the first worker exists, before its initializer
    ignores SIGINT: each worker printed a KeyboardInterrupt traceback from spawn_main."""
    out = tmp_path / "out"
    args = [sys.executable, "-c", "from mirrorkit.cli.main import main; main()", "verify-limits"]
    args += [str(FIXTURES), "--out-dir", str(out), "--jobs", "2", "-q", "--no-advice"]
    proc = subprocess.Popen(args, start_new_session=True, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not _spawned_workers(proc.pid):
            assert proc.poll() is None and time.monotonic() < deadline, "no worker started"
            time.sleep(0.002)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Error" not in err.replace("mirrorkit: error:", ""), err
    assert err.strip() == "mirrorkit: error: interrupted by SIGINT; no partial output is left"


@pytest.mark.parametrize(("name", "code"), [("SIGTERM", 143), ("SIGHUP", 129)])
def test_render_stopped_after_three_seconds_cleans_up_and_exits_128_plus_n(
    tmp_path: Path, name: str, code: int
) -> None:
    log = FIXTURES / "hand_nexus.csv"
    args = [sys.executable, "-c", "from mirrorkit.cli.main import main; main()", "render", str(log)]
    proc = subprocess.Popen(
        [*args, "--subject", "Hand", "-o", "x.rrd", "-q"], cwd=tmp_path, stderr=subprocess.PIPE, text=True
    )
    # Stopped once the run has begun (its output claimed: the temporary file exists), however loaded
    # the machine (a signal during the imports ends any program before it can clean up).
    began = time.monotonic()
    while proc.poll() is None and not any(p.name.endswith(".tmp") for p in tmp_path.iterdir()):
        assert time.monotonic() - began < 120, "render did not start its output within 120 s"
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(getattr(signal, name))
    _, err = proc.communicate(timeout=60)
    if proc.returncode == -getattr(signal, name):
        # The run had placed its output and the process was ending (the handlers restored, rerun's
        # threads shutting down): the signal ends it then, with nothing partial left.
        assert [p.name for p in tmp_path.iterdir()] == ["x.rrd"], err
        return
    assert proc.returncode in (code, 0, 1), err  # 0 or 1 (a check failed): it had finished before
    if proc.returncode == code:
        assert err.strip() == f"mirrorkit: error: interrupted by {name}; no partial output is left"
        assert list(tmp_path.iterdir()) == []


# --- the environment at fault: exit 3, not 4 -------------------------------------------------------


def test_a_bag_whose_storage_is_a_fifo_is_refused_at_once(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(FIXTURES / "hand_ros2_tf", bag)
    (storage,) = bag.glob("*.db3")
    storage.unlink()
    os.mkfifo(storage)
    args = [sys.executable, "-c", "from mirrorkit.cli.main import main; main()", "info", str(bag)]
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True)
    try:
        _, err = proc.communicate(timeout=60)  # sqlite3 waited on the FIFO for ever, through SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3, err
    assert err.strip().endswith("the bag holds hand_ros2_tf.db3, a FIFO, not a regular file; "
                                "a bag's storage files must be regular files; copy the bag")  # fmt: skip


@pytest.mark.slow
def test_a_log_of_the_root_folder_ends_within_its_bound() -> None:
    began = time.monotonic()
    mirrorkit("info", "/").error(3, "/: more than 20,000 files and folders to search")
    assert time.monotonic() - began < 120


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("srdf", "a\\u0000b.srdf", "got 'a\\x00b.srdf'"),
        ("name", "a" * 4096 + ".urdf", "(4,103 characters)"),
    ],
)
def test_config_names_a_file_system_cannot_hold_are_refused(
    tmp_path: Path, key: str, value: str, words: str
) -> None:
    config = tmp_path / "c.toml"
    config.write_text(f'[robot]\n{key} = "{value}"\n')
    mirrorkit("verify-limits", NEXUS, "--subject", "Hand", "--config", config, "-q").error(
        3, f"[robot] {key} must be a name", words
    )


def test_a_robot_path_longer_than_the_file_system_takes_is_exit_3(tmp_path: Path) -> None:
    urdf = str(tmp_path / ("x" * 300 + ".urdf"))
    mirrorkit("verify-limits", NEXUS, "--subject", "Hand", "--robot", urdf, "-q").error(
        3, "cannot look up the URDF: File name too long"
    )


def test_a_damaged_byte_in_a_ros2_bags_mcap_chunk_fails_its_crc_naming_the_chunk(tmp_path: Path) -> None:
    """Issue 25 item 3 for the MCAP storage of a ROS 2 bag: the fixture's chunk records no CRC (0);
    given its true CRC-32 it reads as before, and with one byte of its records flipped it is exit 3
    naming the storage file and the chunk (rosbags itself would read the byte as data)."""
    import zlib

    bag, storage, data, at = _ros2_mcap_bag(tmp_path)
    # opcode, length | start, end, uncompressed size, CRC | compression (4 + 0 bytes) | records (8 + them)
    size = struct.unpack_from("<Q", data, at + 9 + 16)[0]
    compression = struct.unpack_from("<I", data, at + 9 + 28)[0]
    assert compression == 0  # stored as they are: the records are the chunk's bytes
    records = at + 9 + 32 + 8
    struct.pack_into("<I", data, at + 9 + 24, zlib.crc32(data[records : records + size]))
    storage.write_bytes(bytes(data))
    assert mirrorkit("info", bag).code == 0
    data[records + size // 2] ^= 0x01
    storage.write_bytes(bytes(data))
    out = mirrorkit("info", bag)
    out.error(3, f"hand_ros2_mcap.mcap:chunk at byte {at}", "do not match its CRC-32")


@pytest.mark.parametrize(("nsec", "code"), [(1_000_000_000, 3), (4_294_967_295, 3), (999_999_999, 0)])
def test_ros2_stamp_nanoseconds_must_be_below_a_second(tmp_path: Path, nsec: int, code: int) -> None:
    """Issue 25 item 3 for ROS 2: the third pose message of the fixture's MCAP storage (a chunk
    stored as it is, no CRC recorded) with ``header.stamp.nanosec`` set to ``nsec``."""
    bag, storage, data, at = _ros2_mcap_bag(tmp_path)
    record, end = at + 9 + 40, at + 9 + 40 + struct.unpack_from("<Q", data, at + 9 + 16)[0]
    seen = 0
    while record < end:  # Message records: channel u16, sequence u32, log and publish time u64, data
        opcode, length = data[record], struct.unpack_from("<Q", data, record + 1)[0]
        if opcode == 0x05:
            seen += 1
            if seen == 3:
                # CDR: the encapsulation (4 bytes), then header.stamp.sec int32 and nanosec uint32
                struct.pack_into("<I", data, record + 9 + 22 + 8, nsec)
        record += 9 + length
    assert seen > 3
    storage.write_bytes(bytes(data))
    out = mirrorkit("info", bag)
    if code == 0:
        assert out.code == 0, out.stderr
    else:
        out.error(3, "/hand/pose message 2", f"header stamp nsec = {nsec:,} is not below 1,000,000,000")
