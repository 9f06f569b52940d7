"""The one validated configuration object of the service.

Values come from keyword arguments (the CLI) or from ``DMPSEG_*`` environment variables.
:class:`Settings` is built inside :func:`service.api.app.create_app` or the CLI, never at import.
"""

from __future__ import annotations

import ipaddress
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

IpNetwork = ipaddress.IPv4Network | ipaddress.IPv6Network

#: ``DMPSEG_EXECUTOR`` values other than ``local``: a Dask scheduler address.
SCHEDULER_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)(:\d{1,5})?$")


def parse_hosts(entries: Sequence[str]) -> tuple[frozenset[str], tuple[IpNetwork, ...]]:
    """Names and networks of ``DMPSEG_CALLBACK_HOSTS`` entries.

    Raises
    ------
    ValueError
        An entry that looks like an address or network but is not one.
    """
    names: set[str] = set()
    networks: list[IpNetwork] = []
    for entry in (e.strip() for e in entries):
        if not entry:
            continue
        if "/" in entry or _looks_like_address(entry):
            try:
                networks.append(ipaddress.ip_network(entry.strip("[]"), strict=False))
            except ValueError as exc:
                raise ValueError(f"DMPSEG_CALLBACK_HOSTS: {entry!r} is not an IP/CIDR") from exc
        else:
            names.add(entry.lower().rstrip("."))
    return frozenset(names), tuple(networks)


def _looks_like_address(entry: str) -> bool:
    return ":" in entry or entry.replace(".", "").isdigit()


def _default_workers() -> int:
    """One worker process per core."""
    return max(1, os.cpu_count() or 1)


class Settings(BaseSettings):
    """Configuration of the HTTP service and the command line.

    Attributes
    ----------
    db : Path
        SQLite file (created with its parent directory if missing). ``DMPSEG_DB``.
    workers : int
        Worker processes of the pool (default: one per core). ``DMPSEG_WORKERS``.
    max_upload_mb : float
        Largest request body accepted, in MiB (413 beyond). ``DMPSEG_MAX_UPLOAD_MB``.
    api_keys : list of str
        Accepted bearer keys, comma-separated in ``DMPSEG_API_KEYS``; empty disables auth.
        With keys, every path but ``/health`` and ``/ready`` needs one (docs included).
    open_page : bool
        With keys set, still serve the browser page (``/``, ``/static/``: no data) without
        one so it can ask for the key; ``false`` requires the key there too.
        ``DMPSEG_OPEN_PAGE``.
    seed_libraries : bool
        On an empty database, create the ``drawing-2d`` and ``kitchen-3d`` libraries from
        the bundled fixtures. ``DMPSEG_SEED_LIBRARIES``.
    callback_secret : str
        Key of the HMAC-SHA256 signature of job notifications sent to a ``callback_url``;
        empty refuses ``callback_url``. ``DMPSEG_CALLBACK_SECRET``.
    job_timeout : float
        Time limit of one segmentation job in seconds; a job running past it is stopped
        and fails with the problem ``job-timeout``. ``DMPSEG_JOB_TIMEOUT``.
    callback_hosts : list of str
        Where callbacks may go, comma-separated in ``DMPSEG_CALLBACK_HOSTS``: host names
        and IP addresses or CIDR networks. Empty: public addresses only; private,
        loopback and link-local ones are refused unless listed (checked on the resolved
        addresses, at submission and before each attempt).
    executor : str
        ``local`` (a process pool of ``workers`` processes) or the address of a Dask
        scheduler, ``tcp://host:port`` (needs ``dmpseg[dask]``). ``DMPSEG_EXECUTOR``.
    warm_up : bool
        Warm every worker before the first job (kernels loaded, the tables of the
        libraries in use built) and again after a library in use changed; ``/ready``
        is 503 until the first warm-up ended. ``DMPSEG_WARM_UP``.
    """

    model_config = SettingsConfigDict(env_prefix="DMPSEG_", extra="ignore")

    db: Path = Path("data/dmpseg.sqlite3")
    workers: int = Field(default_factory=_default_workers, ge=1, le=256)
    max_upload_mb: float = Field(default=200.0, gt=0)
    api_keys: Annotated[list[str], NoDecode] = Field(default_factory=list, repr=False)
    open_page: bool = True
    seed_libraries: bool = True
    callback_secret: str = Field(default="", repr=False)
    callback_hosts: Annotated[list[str], NoDecode] = Field(default_factory=list)
    job_timeout: float = Field(default=600.0, gt=0, le=7 * 24 * 3600)
    executor: str = "local"
    warm_up: bool = True

    @field_validator("api_keys", mode="before")
    @classmethod
    def _split_keys(cls, value: object) -> object:
        """Accept ``"k1,k2"`` as well as a list; drop blanks."""
        if isinstance(value, str):
            return [key.strip() for key in value.split(",") if key.strip()]
        return value

    @field_validator("callback_hosts", mode="before")
    @classmethod
    def _split_hosts(cls, value: object) -> object:
        """``"a.lab,10.0.0.0/8"`` or a list; every address or network must parse."""
        hosts = value.split(",") if isinstance(value, str) else value
        hosts = [str(h).strip() for h in hosts or [] if str(h).strip()]
        parse_hosts(hosts)
        return hosts

    @field_validator("executor")
    @classmethod
    def _check_executor(cls, value: str) -> str:
        """``local`` or a scheduler address such as ``tcp://scheduler:8786``."""
        value = value.strip()
        if value != "local" and not SCHEDULER_ADDRESS.match(value):
            raise ValueError(
                f"executor must be 'local' or a Dask scheduler address like "
                f"'tcp://scheduler:8786', got {value!r}"
            )
        return value

    @property
    def max_upload_bytes(self) -> int:
        """The upload cap in bytes."""
        return int(self.max_upload_mb * 1024 * 1024)
