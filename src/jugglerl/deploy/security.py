"""Who may talk to the vehicle: the pre-shared key and the allowed source addresses, in one place.

Every transport opened through :mod:`jugglerl.deploy.endpoints` takes a :class:`LinkSecurity`:

* ``key``: 32 random bytes shared by the state sender, the runtime and the command receiver (the
  twin, or the flight controller for MAVLink 2 signing). LCP v2 datagrams carry a keyed BLAKE2b tag
  under it; without the key nobody can forge or alter a state or a command. Key files hold the key
  as 64 hex characters and must not be readable by group or others (like ssh keys);
  :func:`write_key_file` makes one (``jugglerl deploy keygen``).
* ``allow``: the IP addresses a receiver accepts datagrams (or a TCP connection) from. A receiver
  bound to a loopback address accepts only ``127.0.0.1`` unless told otherwise; one bound to any
  other interface must be given its senders explicitly. A wildcard bind (``0.0.0.0``, ``::``) is
  refused: bind the interface the sender is on.
"""

from __future__ import annotations

import ipaddress
import os
import secrets
import socket
import stat
from dataclasses import dataclass
from pathlib import Path

KEY_BYTES = 32
"""Pre-shared key length (also the MAVLink 2 signing secret key length)."""


@dataclass(frozen=True)
class LinkSecurity:
    """Authentication and source filtering for every LCP/MAVLink endpoint of one process."""

    key: bytes | None = None
    """Pre-shared key (``KEY_BYTES``); None: unauthenticated (``--no-auth``, loopback experiments only)."""
    allow: tuple[str, ...] = ()
    """Source IP addresses receivers accept; () -> loopback only for a loopback bind, else an error."""

    def __post_init__(self) -> None:
        if self.key is not None and len(self.key) != KEY_BYTES:
            raise ValueError(f"LinkSecurity.key must be {KEY_BYTES} bytes (got {len(self.key)})")
        for a in self.allow:
            try:
                ipaddress.ip_address(a)
            except ValueError:
                raise ValueError(f"LinkSecurity.allow: {a!r} is not an IP address (resolve names first)") from None


def read_key_file(path: Path) -> bytes:
    """The key in ``path`` (64 hex characters); ValueError naming the problem (permissions, format)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"key file not found: {path}")
    mode = path.stat().st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ValueError(f"key file {path} is accessible by group/others (mode {stat.filemode(mode)}); "
                         f"run: chmod 600 {path}")
    if path.stat().st_size > 1024:
        raise ValueError(f"key file {path}: expected {2 * KEY_BYTES} hex characters, file is larger")
    text = path.read_text(errors="replace").strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ValueError(f"key file {path}: expected {2 * KEY_BYTES} hex characters (jugglerl deploy keygen)")
    return key


def write_key_file(path: Path, overwrite: bool = False) -> Path:
    """Write a new random key to ``path`` with mode 0600; FileExistsError unless ``overwrite``."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass --force to replace the key")
    if path.is_dir():
        raise ValueError(f"key file {path} is a directory")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(KEY_BYTES) + "\n")
    os.chmod(path, 0o600)
    return path


def resolve_host(host: str, what: str) -> str:
    """``host`` as an IPv4 address; ValueError naming ``what`` if it does not resolve."""
    try:
        return socket.gethostbyname(host)
    except (OSError, UnicodeError):
        raise ValueError(f"{what}: cannot resolve host {host!r}") from None


def bind_address(host: str, what: str) -> str:
    """The IP to bind for ``host``; refuses wildcard binds."""
    ip = resolve_host(host, what) if host else "0.0.0.0"
    if ipaddress.ip_address(ip).is_unspecified:
        raise ValueError(f"{what}: refusing to bind {ip} (every interface); bind the interface address the "
                         "sender is on, e.g. 127.0.0.1 or 192.168.1.10, and name the sender with --allow")
    return ip


def allowed_sources(bound_ip: str, security: LinkSecurity, what: str) -> frozenset[str]:
    """The source IPs a receiver bound to ``bound_ip`` accepts (see the module docstring)."""
    if security.allow:
        return frozenset(security.allow)
    if ipaddress.ip_address(bound_ip).is_loopback:
        return frozenset({"127.0.0.1", bound_ip})
    raise ValueError(f"{what}: bound to {bound_ip}, so name the sender's address with --allow ADDR "
                     "(receivers accept only configured sources)")
