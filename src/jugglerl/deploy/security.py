"""Who may talk to the vehicle: the pre-shared key and the allowed source addresses, in one place.

Every transport opened through :mod:`jugglerl.deploy.endpoints` takes a :class:`LinkSecurity`:

* ``key``: 32 random bytes shared by the state sender, the runtime and the command receiver (the
  twin, or the flight controller for MAVLink 2 signing). LCP v3 datagrams carry a keyed BLAKE2b tag
  under it; without the key nobody can forge or alter a state or a command. Key files hold the key
  as 64 hex characters and must not be readable by group or others (like ssh keys);
  :func:`write_key_file` makes one (``jugglerl deploy keygen``).
* ``allow``: the IP addresses a receiver accepts datagrams (or a TCP connection) from. A receiver
  bound to a loopback address accepts only ``127.0.0.1`` unless told otherwise; one bound to any
  other interface must be given its senders explicitly. A wildcard bind (``0.0.0.0``, ``::``) is
  refused: bind the interface the sender is on. Allowed sources are unicast IPv4 addresses (IPv6
  is not supported by the LCP and MAVLink endpoints).
* ``max_clock_offset``: the replay guard's freshness window (``lcp`` module docstring): a datagram
  whose authenticated sender time is further than this from the receiver's clock is refused.
"""

from __future__ import annotations

import ipaddress
import math
import os
import secrets
import socket
import stat
from dataclasses import dataclass
from pathlib import Path

from jugglerl.deploy.lcp import DEFAULT_WINDOW_NS, MAX_WINDOW_NS

KEY_BYTES = 32
"""Pre-shared key length (also the MAVLink 2 signing secret key length)."""


@dataclass(frozen=True)
class LinkSecurity:
    """Authentication and source filtering for every LCP/MAVLink endpoint of one process."""

    key: bytes | None = None
    """Pre-shared key (``KEY_BYTES``); None: unauthenticated (``--no-auth``, loopback experiments only)."""
    allow: tuple[str, ...] = ()
    """Source IP addresses receivers accept; () -> loopback only for a loopback bind, else an error."""
    max_clock_offset: float = DEFAULT_WINDOW_NS / 1e9
    """Freshness window of the replay guard, s: largest |sender time - receiver time| a datagram may show
    (clock offset plus transport delay); a receiver also refuses anything stamped before it started.
    In (0, 60]."""

    def __post_init__(self) -> None:
        if self.key is not None and len(self.key) != KEY_BYTES:
            raise ValueError(f"LinkSecurity.key must be {KEY_BYTES} bytes (got {len(self.key)})")
        for a in self.allow:
            check_source_address(a, "LinkSecurity.allow")
        if not (math.isfinite(self.max_clock_offset) and 0 < self.max_clock_offset <= MAX_WINDOW_NS / 1e9):
            raise ValueError(f"LinkSecurity.max_clock_offset must be in (0, {MAX_WINDOW_NS / 1e9:g}] s "
                             f"(got {self.max_clock_offset})")

    @property
    def window_ns(self) -> int:
        """``max_clock_offset`` in ns (the receivers' freshness window)."""
        return max(1, round(self.max_clock_offset * 1e9))


def check_source_address(addr: str, what: str) -> str:
    """``addr`` if it is a unicast IPv4 address a sender can have; ValueError naming ``what`` otherwise."""
    try:
        ip = ipaddress.ip_address(addr)
    except ValueError:
        raise ValueError(f"{what}: {addr!r} is not an IP address (resolve names first)") from None
    if ip.version != 4:
        raise ValueError(f"{what}: {addr!r} is an IPv6 address; LCP and MAVLink endpoints are IPv4 only")
    if ip.is_unspecified or ip.is_multicast or ip == ipaddress.ip_address("255.255.255.255"):
        raise ValueError(f"{what}: {addr!r} is not a sender address (unspecified, multicast or broadcast); name "
                         "the sender's own IPv4 address")
    return addr


def read_key_file(path: Path) -> bytes:
    """The key in ``path`` (64 hex characters); ValueError naming the problem (permissions, format)."""
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise FileNotFoundError(f"key file not found: {path}") from None
    except OSError as exc:
        raise ValueError(f"key file {str(path)!r}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"key file {path} is not a regular file")
    mode = st.st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ValueError(f"key file {path} is accessible by group/others (mode {stat.filemode(mode)}); "
                         f"run: chmod 600 {path}")
    if st.st_size > 1024:
        raise ValueError(f"key file {path}: expected {2 * KEY_BYTES} hex characters, file is larger")
    try:
        text = path.read_text(errors="replace").strip()
    except OSError as exc:
        raise ValueError(f"key file {path}: {exc.strerror}") from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ValueError(f"key file {path}: expected {2 * KEY_BYTES} hex characters (jugglerl deploy keygen)")
    return key


def write_key_file(path: Path, overwrite: bool = False) -> Path:
    """Write a new random key to ``path`` with mode 0600; FileExistsError unless ``overwrite``.

    The key is written to a new file beside ``path`` (``O_EXCL | O_NOFOLLOW``, mode 0600, fsync) and renamed
    over it, so a reader sees the old key or the new one, never a part. ``path`` must not be a symbolic link
    (refused, never followed); a folder above it that does not exist is created. ValueError on anything that
    cannot be written.
    """
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise ValueError(f"key file {str(path)!r}: {exc.strerror}") from None
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise ValueError(f"key file {path} is a symbolic link; refusing to follow it (remove it or give the "
                             "real path)")
        if stat.S_ISDIR(st.st_mode):
            raise ValueError(f"key file {path} is a directory")
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"key file {path} is not a regular file")
        if not overwrite:
            raise FileExistsError(f"{path} exists; pass --force to replace the key")
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"key file {path}: cannot create the folder {folder}: {exc.strerror or exc}") from None
    tmp = folder / f".{path.name}.{secrets.token_hex(8)}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    except OSError as exc:
        raise ValueError(f"key file {path}: cannot write in {folder}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_hex(KEY_BYTES) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ValueError(f"key file {path}: {exc.strerror}") from None
    return path


def resolve_host(host: str, what: str) -> str:
    """``host`` as an IPv4 address; ValueError naming ``what`` if it is empty, IPv6 or does not resolve."""
    if not host:
        raise ValueError(f"{what}: empty host name")
    if ":" in host:
        raise ValueError(f"{what}: {host!r} is an IPv6 address; LCP and MAVLink endpoints are IPv4 only")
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
