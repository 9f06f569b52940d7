"""The Dockerfile runs what exists: the paths it copies, the entry point, the health URL."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = (ROOT / "Dockerfile").read_text()


def _instructions(name: str) -> list[str]:
    return [m.group(1) for m in re.finditer(rf"^{name}\s+(.+)$", DOCKERFILE, re.MULTILINE)]


def test_copied_paths_exist() -> None:
    """Every COPY source is a file or directory of the repository."""
    sources = [part for line in _instructions("COPY") for part in line.split()[:-1]]
    assert sources
    for source in sources:
        assert (ROOT / source).exists(), source


def test_command_is_the_installed_dmpseg_entry_point() -> None:
    """CMD runs `dmpseg serve`, and pyproject maps dmpseg to service.cli:main."""
    [cmd] = _instructions("CMD")
    argv = json.loads(cmd)
    assert argv[:2] == ["dmpseg", "serve"]
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    module, function = scripts["dmpseg"].split(":")
    import importlib

    assert callable(getattr(importlib.import_module(module), function))


def test_command_line_arguments_parse() -> None:
    """The CMD's arguments are accepted by the CLI parser."""
    from service.cli import build_parser

    [cmd] = _instructions("CMD")
    args = build_parser().parse_args(json.loads(cmd)[1:])
    assert (args.command, args.host, args.db) == ("serve", "0.0.0.0", "/data/dmpseg.sqlite3")


def test_runs_as_non_root_with_data_volume_and_healthcheck() -> None:
    """A USER other than root, /data as a volume, a HEALTHCHECK on /health without curl."""
    assert _instructions("FROM") == ["python:3.11-slim"]
    [user] = _instructions("USER")
    assert user not in ("root", "0")
    assert '"/data"' in _instructions("VOLUME")[0]
    assert "HEALTHCHECK" in DOCKERFILE and "/health" in DOCKERFILE
    assert "curl" not in DOCKERFILE


def test_dask_extra_can_be_built_into_the_image() -> None:
    """The EXTRAS build argument installs a pyproject extra, and `dask` is one of them."""
    assert _instructions("ARG") == ['EXTRAS=""']
    assert 'pip install ".${EXTRAS:+[$EXTRAS]}"' in DOCKERFILE
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    assert any(dep.startswith("distributed") for dep in extras["dask"])


def test_compose_runs_the_api_on_a_scheduler_and_two_workers() -> None:
    """docker-compose.yml: api, scheduler and two workers from this Dockerfile with the dask
    extra; the API's DMPSEG_EXECUTOR names the scheduler's port, which the settings accept."""
    import yaml

    from service.settings import Settings

    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    assert set(services) == {"api", "scheduler", "worker"}
    for service in services.values():
        assert service["build"] == {"context": ".", "args": {"EXTRAS": "dask"}}
    scheduler, worker, api = services["scheduler"], services["worker"], services["api"]
    assert scheduler["command"][:4] == ["dask", "scheduler", "--port", "8786"]
    assert worker["command"][:3] == ["dask", "worker", "tcp://scheduler:8786"]
    assert worker["deploy"]["replicas"] == 2
    executor = api["environment"]["DMPSEG_EXECUTOR"]
    assert executor == "tcp://scheduler:8786"
    assert Settings(executor=executor).executor == executor
    assert "command" not in api  # the image's CMD: dmpseg serve on /data
    assert api["volumes"] == ["dmpseg-data:/data"]
