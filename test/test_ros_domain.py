"""The ROS domain allocator: concurrent leases differ, a dead holder frees its id, exhaustion.

The holders are separate processes (flock is per open file, and the point is processes that
do not know each other); each prints its id and then waits for stdin to close.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from swimmer_sim.ros_domain import (
    DOMAIN_IDS,
    DomainsExhaustedError,
    allocate_domain_id,
    default_lock_dir,
)

HOLDER = ("import sys\n"
          "from swimmer_sim.ros_domain import allocate_domain_id\n"
          "lease = allocate_domain_id(sys.argv[1], range(int(sys.argv[2]), int(sys.argv[3])))\n"
          "print(lease.domain_id, flush=True)\n"
          "sys.stdin.read()\n")


def start_holder(lock_dir, ids=DOMAIN_IDS):
    """A process holding a lease from ``ids``; returns (process, its domain id)."""
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(lock_dir), str(ids[0]),
                             str(ids[-1] + 1)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True)
    line = proc.stdout.readline()     # bounded: the holder prints or dies
    assert line.strip().isdigit(), f"holder failed (status {proc.wait(timeout=30)})"
    return proc, int(line)


def end_holder(proc):
    proc.stdin.close()
    proc.wait(timeout=30)


def test_ids_are_the_safe_range_without_the_default_domain():
    assert list(DOMAIN_IDS) == list(range(1, 102))


def test_concurrent_processes_get_different_ids(tmp_path):
    holders = [start_holder(tmp_path) for _ in range(4)]
    try:
        ids = [domain_id for _, domain_id in holders]
        assert len(set(ids)) == len(ids) and all(1 <= i <= 101 for i in ids)
        with allocate_domain_id(tmp_path) as lease:
            assert lease.domain_id not in ids
    finally:
        for proc, _ in holders:
            end_holder(proc)


def test_lease_of_a_sigkilled_holder_is_free_again(tmp_path):
    proc, domain_id = start_holder(tmp_path, range(7, 8))
    with pytest.raises(DomainsExhaustedError):
        allocate_domain_id(tmp_path, range(7, 8))
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    with allocate_domain_id(tmp_path, range(7, 8)) as lease:
        assert lease.domain_id == domain_id == 7
        assert lease.held


def test_release_frees_the_id_in_this_process_too(tmp_path):
    lease = allocate_domain_id(tmp_path, range(3, 4))
    lease.release()
    lease.release()
    assert not lease.held
    with allocate_domain_id(tmp_path, range(3, 4)) as again:
        assert again.domain_id == 3


def test_exhaustion_raises_a_clear_error(tmp_path):
    held = [allocate_domain_id(tmp_path, range(1, 4)) for _ in range(3)]
    try:
        assert sorted(lease.domain_id for lease in held) == [1, 2, 3]
        with pytest.raises(DomainsExhaustedError, match=r"all 3 ROS domain ids 1\.\.3"):
            allocate_domain_id(tmp_path, range(1, 4))
    finally:
        for lease in held:
            lease.release()


def test_scan_starts_at_a_seeded_offset(tmp_path):
    leases = [allocate_domain_id(tmp_path / str(seed), seed=seed) for seed in range(20)]
    try:
        assert len({lease.domain_id for lease in leases}) > 10   # not all start at id 1
    finally:
        for lease in leases:
            lease.release()


def test_default_lock_dir_is_per_user(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    assert default_lock_dir() == tmp_path / "swimmer_sim-ros-domains"
    monkeypatch.delenv("XDG_RUNTIME_DIR")
    assert default_lock_dir().name == f"swimmer_sim-ros-domains-{os.getuid()}"


def test_this_test_run_holds_its_domain():
    """conftest leased ROS_DOMAIN_ID for the session: nobody else can lease it now."""
    import conftest

    domain_id = int(os.environ["ROS_DOMAIN_ID"])
    assert domain_id == conftest.DOMAIN_LEASE.domain_id and domain_id in DOMAIN_IDS
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    code = ("import sys\nfrom swimmer_sim.ros_domain import allocate_domain_id, "
            "DomainsExhaustedError\n"
            f"try:\n    allocate_domain_id(None, [{domain_id}])\nexcept DomainsExhaustedError:\n"
            "    sys.exit(0)\nsys.exit(1)\n")
    done = subprocess.run([sys.executable, "-c", code], timeout=60)
    assert done.returncode == 0

