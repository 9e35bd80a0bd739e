"""Two hosts on one machine: network namespaces joined by a veth pair (iproute2, as root).

Each pair is the test's own (names and a /24 from the pid), with addresses on the veth only
and no route anywhere else; deleting the namespaces removes the veth with them.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path


def available() -> str:
    """'' if this machine can make network namespaces here, else why not."""
    if shutil.which("ip") is None:
        return "no iproute2 `ip` command"
    if os.geteuid() != 0:
        return "network namespaces need root"
    return ""


@dataclass(frozen=True)
class Host:
    namespace: str
    device: str
    address: str

    def command(self, *argv: str) -> list[str]:
        """`argv` run inside this host's namespace."""
        return ["ip", "netns", "exec", self.namespace, *argv]

    def start_node(self, module: str, params_file: Path, *ros_args: str, timeout: float = 60.0,
                   **popen) -> subprocess.Popen:
        """`python -m module` here, with the parameter file a runner on the other host
        writes (`--external`): started once the file is there."""
        deadline = time.monotonic() + timeout
        while not params_file.exists():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{params_file} did not appear in {timeout:g} s")
            time.sleep(0.05)
        return subprocess.Popen(self.command(sys.executable, "-m", module, "--ros-args",
                                             "--params-file", str(params_file), *ros_args),
                                **popen)

    def received_bytes(self) -> int:
        path = f"/sys/class/net/{self.device}/statistics/rx_bytes"
        return int(subprocess.run(self.command("cat", path), capture_output=True, text=True,
                                  check=True).stdout)


def _ip(*argv: str) -> None:
    subprocess.run(["ip", *argv], check=True, capture_output=True)


class VethPair:
    """Context manager: two hosts, `a` and `b`, on one link."""

    def __init__(self, tag: str | None = None):
        tag = tag or str(os.getpid() % 100000)
        subnet = f"10.213.{os.getpid() % 250}"
        self.a = Host(f"fad-{tag}-a", f"fad{tag}a", f"{subnet}.1")
        self.b = Host(f"fad-{tag}-b", f"fad{tag}b", f"{subnet}.2")

    def __enter__(self) -> "VethPair":
        try:
            for host in (self.a, self.b):
                _ip("netns", "add", host.namespace)
            _ip("link", "add", self.a.device, "type", "veth", "peer", "name", self.b.device)
            for host in (self.a, self.b):
                _ip("link", "set", host.device, "netns", host.namespace)
                _ip("-n", host.namespace, "addr", "add", f"{host.address}/24", "dev",
                    host.device)
                _ip("-n", host.namespace, "link", "set", "lo", "up")
                _ip("-n", host.namespace, "link", "set", host.device, "up")
        except subprocess.CalledProcessError:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        for host in (self.a, self.b):
            subprocess.run(["ip", "netns", "del", host.namespace], capture_output=True)
