"""Where callbacks may go: ``DMPSEG_CALLBACK_HOSTS``, checked on the resolved addresses.

Without the setting a callback may go to any public address, and never to a private,
loopback, link-local or otherwise special one. With it, only to the hosts it lists: a
host name (then to whatever that name resolves to) or an IP address or network in CIDR
notation (``10.0.0.0/8``, ``127.0.0.1``, ``::1``). The check runs on the addresses the
name resolves to, when the job is submitted and again before every attempt, and the
request then goes to the address that was checked, so a name that resolves elsewhere
later (DNS rebinding) cannot reach an address that was not allowed.
"""

from __future__ import annotations

import ipaddress
import socket
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from urllib.parse import urlsplit

from service.settings import parse_hosts

IpAddress = ipaddress.IPv4Address | ipaddress.IPv6Address
#: ``resolve(host, port)`` -> the IP addresses of ``host`` as text.
Resolver = Callable[[str, int], list[str]]


class CallbackRefusedError(ValueError):
    """The callback's host or one of its addresses is not allowed (or cannot be resolved)."""


def system_resolver(host: str, port: int) -> list[str]:
    """The addresses ``getaddrinfo`` gives for ``host`` (TCP)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise CallbackRefusedError(f"cannot resolve the host {host!r}: {exc}") from None
    return list(dict.fromkeys(str(info[4][0]) for info in infos))


@dataclass(frozen=True)
class Target:
    """Where to send: the URL's host and port, and the checked address to connect to."""

    host: str
    port: int
    address: str


class CallbackPolicy:
    """The allowlist, and the resolver whose answers it checks (injectable for tests)."""

    def __init__(self, entries: Sequence[str] = (), resolver: Resolver = system_resolver) -> None:
        self.names, self.networks = parse_hosts(entries)
        self.resolver = resolver

    @property
    def restricted(self) -> bool:
        """Whether an allowlist is set (else: public addresses only)."""
        return bool(self.names or self.networks)

    def check(self, url: str) -> Target:
        """The address ``url`` may be sent to now.

        Raises
        ------
        CallbackRefusedError
            Naming the host and the address refused, and why.
        """
        parts = urlsplit(url)
        host = (parts.hostname or "").lower().rstrip(".")
        port = parts.port or (443 if parts.scheme == "https" else 80)
        try:
            addresses = [ipaddress.ip_address(host)]
        except ValueError:
            addresses = [ipaddress.ip_address(a.split("%")[0]) for a in self.resolver(host, port)]
        if not addresses:
            raise CallbackRefusedError(f"the host {host!r} resolves to no address")
        if host not in self.names:
            for address in addresses:
                self._check_address(host, address)
        return Target(host, port, str(addresses[0]))

    def _check_address(self, host: str, address: IpAddress) -> None:
        if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped:
            address = address.ipv4_mapped
        if any(address in network for network in self.networks):
            return
        if self.restricted:
            raise CallbackRefusedError(
                f"the host {host!r} ({address}) is not in DMPSEG_CALLBACK_HOSTS"
            )
        if not address.is_global or address.is_multicast:
            raise CallbackRefusedError(
                f"the host {host!r} resolves to {address}, a {_kind(address)} address; "
                "list it in DMPSEG_CALLBACK_HOSTS to allow it"
            )


def _kind(address: IpAddress) -> str:
    if address.is_unspecified:
        return "unspecified"
    if address.is_loopback:
        return "loopback"
    if address.is_link_local:
        return "link-local"
    if address.is_private:
        return "private"
    return "non-public"
