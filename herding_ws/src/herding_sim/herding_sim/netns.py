"""A lab network on one machine: each dog in a Linux network namespace of its own (root only).

``herd run --netns`` puts every dog (its controller and its bridge) on a host of its own, and the
simulator and monitor (the lab's mocap and recording computer) on a hub host holding a Linux
bridge, the stand-in for the arena's access point:

    hub namespace: bridge hbr 10.77.0.1/24 --- veth --- dog_k namespace: eth0 10.77.0.(10 + k)

DDS then goes over UDP on these links (multicast discovery on the bridge, shared memory off:
``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``), as between the computers of an arena, instead of shared
memory on one host. Optionally ``tc netem`` shapes every link (for example
``delay 5ms 2ms loss 2%``: a dog-to-dog message crosses two links); a kernel without
``sch_netem`` refuses that with a clear error. Everything lives in namespaces made here and
removed by ``close`` (also on failure): no address outside them is ever used.
"""

from __future__ import annotations

import itertools
import os
import subprocess
from collections.abc import Sequence

SUBNET = "10.77.0"
_counter = itertools.count()


class NetnsError(RuntimeError):
    """The lab network cannot be made here (not root, no iproute2, no netem in the kernel)."""


def _ip(*args: str) -> str:
    try:
        r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)
    except FileNotFoundError as e:
        raise NetnsError("--netns needs iproute2's `ip` on PATH") from e
    if r.returncode != 0:
        raise NetnsError(f"`ip {' '.join(args)}` failed: {r.stderr.strip() or r.stdout.strip()}")
    return r.stdout


def namespaces() -> list[str]:
    """The network namespaces that exist now."""
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, check=False).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


class LabNetwork:
    """A hub namespace with a bridge, and one namespace per dog joined to it by a veth pair."""

    def __init__(self, dogs: Sequence[str], netem: str | None = None, tag: str | None = None):
        if os.geteuid() != 0:
            raise NetnsError("--netns makes network namespaces: run as root")
        self.dogs = list(dogs)
        self.netem = netem.split() if netem else None
        self.tag = tag or f"herd{os.getpid()}x{next(_counter)}"
        self.hub = f"{self.tag}-hub"
        self.ns = {d: f"{self.tag}-d{k}" for k, d in enumerate(self.dogs)}
        self.made: list[str] = []
        if len(self.dogs) > 240:
            raise NetnsError(f"--netns takes at most 240 dogs, got {len(self.dogs)}")
        try:
            self._make()
        except BaseException:
            self.close()
            raise

    def _make(self) -> None:
        hub = self.hub
        _ip("netns", "add", hub)
        self.made.append(hub)
        _ip("-n", hub, "link", "set", "lo", "up")
        _ip("-n", hub, "link", "add", "hbr", "type", "bridge")
        _ip("-n", hub, "addr", "add", f"{SUBNET}.1/24", "dev", "hbr")
        _ip("-n", hub, "link", "set", "hbr", "up")
        _ip("-n", hub, "route", "add", "224.0.0.0/4", "dev", "hbr")
        for k, d in enumerate(self.dogs):
            ns = self.ns[d]
            _ip("netns", "add", ns)
            self.made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            # both ends are made inside the hub, then one end moves to the dog: nothing in the root namespace
            _ip("-n", hub, "link", "add", f"vd{k}", "type", "veth", "peer", "name", "eth0", "netns", ns)
            _ip("-n", hub, "link", "set", f"vd{k}", "master", "hbr")
            _ip("-n", hub, "link", "set", f"vd{k}", "up")
            _ip("-n", ns, "addr", "add", f"{SUBNET}.{10 + k}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", "eth0")
            if self.netem:
                self._shape(hub, f"vd{k}")
                self._shape(ns, "eth0")

    def _shape(self, ns: str, dev: str) -> None:
        assert self.netem is not None
        cmd = ["tc", "-n", ns, "qdisc", "add", "dev", dev, "root", "netem", *self.netem]
        r = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if r.returncode != 0:
            err = r.stderr.strip()
            hint = " (this kernel has no sch_netem)" if "unknown" in err.lower() else ""
            raise NetnsError(f"tc netem {' '.join(self.netem)!s} refused{hint}: {err}")

    def prefix(self, dog: str | None) -> list[str]:
        """The argv prefix that runs a process on dog ``dog``'s host (None: the hub)."""
        return ["ip", "netns", "exec", self.hub if dog is None else self.ns[dog]]

    def env(self, env: dict[str, str]) -> dict[str, str]:
        """DDS over the links: subnet discovery, UDP only (no shared memory between hosts)."""
        return {**env, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}

    def link_bytes(self) -> dict[str, dict[str, int]]:
        """Bytes each dog's host sent and received on its link."""
        out = {}
        for d, ns in self.ns.items():
            files = [f"/sys/class/net/eth0/statistics/{k}" for k in ("tx_bytes", "rx_bytes")]
            r = subprocess.run(["ip", "netns", "exec", ns, "cat", *files], capture_output=True, text=True, check=False)
            vals = r.stdout.split()
            out[d] = {"tx_bytes": int(vals[0]), "rx_bytes": int(vals[1])} if len(vals) == 2 else {}
        return out

    def describe(self) -> dict:
        return {
            "hub": self.hub,
            "dogs": dict(self.ns),
            "subnet": f"{SUBNET}.0/24",
            "netem": " ".join(self.netem) if self.netem else None,
        }

    def close(self) -> None:
        """Remove every namespace made here (their links go with them)."""
        for ns in reversed(self.made):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, check=False)
        self.made = []

    def __enter__(self) -> LabNetwork:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
