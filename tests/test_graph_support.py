"""The tests' own ROS domains: two test processes never share one."""

import collections
import subprocess
import sys

import pytest

import graph_support

HOLD = ("import fcntl, os, sys, time\n"
        "fd = os.open(sys.argv[1], os.O_CREAT | os.O_RDWR)\n"
        "fcntl.flock(fd, fcntl.LOCK_EX)\n"
        "print('held', flush=True)\n"
        "sys.stdin.read()\n")


def test_a_domain_another_process_holds_is_never_claimed(tmp_path, monkeypatch):
    monkeypatch.setattr(graph_support, "DOMAIN_LOCKS", tmp_path)
    monkeypatch.setattr(graph_support, "DOMAINS", range(1, 4))
    monkeypatch.setattr(graph_support, "_held", collections.deque())
    other = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path / "2.lock")],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert other.stdout.readline().strip() == "held"
        claimed = {graph_support.claim_domain(), graph_support.claim_domain()}
        assert claimed == {1, 3}  # never 2, and never one this process holds already
        with pytest.raises(RuntimeError, match="every test ROS domain"):
            graph_support.claim_domain()
    finally:
        other.communicate("", timeout=10)
    # holding one claim at most, this process releases its older ones; 2 is free now
    monkeypatch.setattr(graph_support, "HELD_DOMAINS", 1)
    assert len({graph_support.claim_domain() for _ in range(6)}) >= 2
