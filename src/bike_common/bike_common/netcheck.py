"""Which UDP/TCP addresses a process has bound, read from ``/proc`` (Linux; no rclpy)."""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path


def _socket_inodes(pid: int) -> set[int]:
    inodes = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    return inodes


def _decode(hex_addr: str) -> tuple[str, int]:
    addr, port = hex_addr.split(":")
    raw = bytes.fromhex(addr)
    if len(raw) == 4:
        ip = ipaddress.IPv4Address(raw[::-1])
    else:  # /proc/net/udp6: four little-endian 32-bit words
        ip = ipaddress.IPv6Address(b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))
    return str(ip), int(port, 16)


def bound_addresses(pid: int, protocols: tuple[str, ...] = ("udp", "udp6", "tcp", "tcp6")
                    ) -> list[tuple[str, str, int]]:
    """``[(protocol, local_ip, local_port), ...]`` of every socket the process holds."""
    inodes = _socket_inodes(pid)
    out = []
    for proto in protocols:
        table = Path(f"/proc/{pid}/net/{proto}")
        if not table.exists():
            continue
        for line in table.read_text().splitlines()[1:]:
            cols = line.split()
            if len(cols) > 9 and int(cols[9]) in inodes:
                ip, port = _decode(cols[1])
                out.append((proto, ip, port))
    return out


def non_local(addresses: list[tuple[str, str, int]]) -> list[tuple[str, str, int]]:
    """The entries bound to neither a loopback nor the wildcard address."""
    bad = []
    for entry in addresses:
        ip = ipaddress.ip_address(entry[1])
        if not (ip.is_loopback or ip.is_unspecified):
            bad.append(entry)
    return bad
