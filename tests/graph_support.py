"""Running the real node graph from tests: isolated ROS domains, runner and probe processes."""

from __future__ import annotations

import collections
import fcntl
import itertools
import json
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_counter = itertools.count()
# ROS domains 1-101 (0 is everyone's default; above 101 the ports reach Linux's ephemeral
# range), each claimed by an exclusive lock file, so that two test processes (xdist's
# workers, or a second suite beside this one) never share one: a pid-derived number alone
# collided, and a test's graph then saw the other's controller as an intruder.
DOMAINS = range(1, 102)
DOMAIN_LOCKS = Path(tempfile.gettempdir()) / "fad-test-ros-domains"
HELD_DOMAINS = 4  # a test uses at most two at once; older claims are released
_held: collections.deque[int] = collections.deque()


def claim_domain() -> int:
    """A ROS domain no other test process holds; this process keeps it for its next few
    claims (its graph is stopped by then)."""
    DOMAIN_LOCKS.mkdir(exist_ok=True)
    first = os.getpid() * 7 + next(_counter) * 13
    for offset in range(len(DOMAINS)):
        domain = DOMAINS[(first + offset) % len(DOMAINS)]
        fd = os.open(DOMAIN_LOCKS / f"{domain}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        _held.append(fd)
        while len(_held) > HELD_DOMAINS:
            os.close(_held.popleft())
        return domain
    raise RuntimeError(f"every test ROS domain ({DOMAINS.start}-{DOMAINS.stop - 1}) is "
                       f"held by another test process ({DOMAIN_LOCKS})")


def isolated_env() -> dict[str, str]:
    """A ROS domain of this test's own (`claim_domain`) on the local host only."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(claim_domain())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = str(ROOT)
    return env


def launch(*args: str, env=None, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "launch_fad.py"), *args],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env=env or isolated_env())


def launch_json(*args: str, **kw) -> dict:
    result = launch(*args, "--json", **kw)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def start(*args: str, env) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(ROOT / "launch_fad.py"), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env=env)


def stop(runner: subprocess.Popen) -> str:
    """Interrupt the runner if it still runs (kill it if that does not end it); its stderr
    (its stdout is kept as `runner.final_stdout`)."""
    if runner.poll() is None:
        runner.send_signal(signal.SIGINT)
    try:  # the runner's own ladder (SIGINT, SIGTERM, SIGKILL to a node) takes 46 s at most
        out, err = runner.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        runner.kill()
        out, err = runner.communicate()
    runner.final_stdout = out or ""
    return err


def ended(runner: subprocess.Popen, timeout: float) -> str:
    """The stderr of a runner that must end by itself within `timeout` s; if it does not,
    stop it and fail the test with what it printed (its stdout: `runner.final_stdout`)."""
    try:
        out, err = runner.communicate(timeout=timeout)
        runner.final_stdout = out or ""
        return err
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the runner still ran after {timeout:g} s:\n{stop(runner)}")


def probe(script: str, *args: str, env, timeout: float = 60.0):
    """Run tests/probes/SCRIPT in its own process (a separate rclpy participant)."""
    return probe_result(start_probe(script, *args, env=env), timeout)


def start_probe(script: str, *args: str, env) -> subprocess.Popen:
    """tests/probes/SCRIPT started, not waited for: started with the graph, its own
    start-up (imports, discovery: 15 s seen on a slow day) overlaps the graph's."""
    return subprocess.Popen([sys.executable, str(ROOT / "tests" / "probes" / script), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env=env)


def probe_result(process: subprocess.Popen, timeout: float = 60.0):
    """The JSON a started probe printed last; it must have succeeded."""
    try:
        out, err = process.communicate(timeout=timeout)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def json_lines(process: subprocess.Popen) -> queue.Queue:
    """The JSON lines a started probe prints, each put in the queue as it comes."""
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(json.loads(line)) for line in process.stdout],
                     daemon=True).start()
    return lines


def next_where(lines: queue.Queue, wanted, timeout: float):
    """The next of `lines` for which `wanted` holds, within `timeout` s."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        try:
            line = lines.get(timeout=left)
        except queue.Empty:
            break
        if wanted(line):
            return line
    raise AssertionError(f"no such line within {timeout:g} s")


def one_clean_line(stderr: str) -> str:
    """The runner's or node's error output: exactly one line, no traceback."""
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


def assert_error(result: subprocess.CompletedProcess, words, code: int = 2) -> None:
    """Exit `code` and one clean line holding every one of `words`."""
    assert result.returncode == code, (result.returncode, result.stderr)
    line = one_clean_line(result.stderr)
    for word in words:
        assert word in line, (word, line)


def child_pid(runner: subprocess.Popen, module: str, limit: float = 30.0) -> int:
    """The pid of the runner's child that runs `python -m module`."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if runner.poll() is not None:
            raise AssertionError(f"the runner ended (code {runner.returncode}) before "
                                 f"{module} was found:\n{stop(runner)}")
        for pid in Path(f"/proc/{runner.pid}/task/{runner.pid}/children").read_text().split():
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except FileNotFoundError:
                continue
            if module.encode() in cmdline:
                return int(pid)
        time.sleep(0.1)
    raise AssertionError(f"{module} never started")
