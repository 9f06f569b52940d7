"""DMPSEG_CALLBACK_HOSTS: callbacks go only where allowed, judged on the resolved addresses.

Every check here runs on the addresses an injected resolver returns; nothing is sent
anywhere but to 127.0.0.1.
"""

from __future__ import annotations

import asyncio

import pydantic
import pytest

from service.jobs.callback_hosts import CallbackPolicy, CallbackRefusedError
from service.settings import Settings
from tests.service.conftest import build_sequence_csv


class Resolver:
    """Answers each lookup with the next list of addresses (the last one repeats)."""

    def __init__(self, *answers: list[str]) -> None:
        self.answers = list(answers)
        self.calls: list[str] = []

    def __call__(self, host: str, port: int) -> list[str]:
        self.calls.append(host)
        return self.answers.pop(0) if len(self.answers) > 1 else self.answers[0]


@pytest.mark.parametrize(
    ("address", "kind"),
    [
        ("127.0.0.1", "loopback"),
        ("10.1.2.3", "private"),
        ("172.16.0.9", "private"),
        ("192.168.1.20", "private"),
        ("169.254.169.254", "link-local"),
        ("::1", "loopback"),
        ("fe80::1", "link-local"),
        ("fd00::5", "private"),
        ("::ffff:10.0.0.1", "private"),
        ("100.64.0.1", "non-public"),
        ("0.0.0.0", "unspecified"),
    ],
)
def test_unlisted_special_addresses_are_refused(address: str, kind: str) -> None:
    """A name resolving to a loopback, private, link-local or other special address is
    refused when the allowlist is empty, naming the address and its kind."""
    policy = CallbackPolicy((), resolver=Resolver([address]))
    with pytest.raises(CallbackRefusedError, match=f"a {kind} address"):
        policy.check("https://hooks.example.org/done")


def test_a_public_address_is_allowed_without_a_list() -> None:
    """With no allowlist a public address passes, and is the one to connect to."""
    policy = CallbackPolicy((), resolver=Resolver(["93.184.216.34"]))
    target = policy.check("https://hooks.example.org:8443/done")
    assert (target.host, target.port, target.address) == (
        "hooks.example.org",
        8443,
        "93.184.216.34",
    )


def test_one_private_address_among_public_ones_refuses_the_host() -> None:
    """Every address a name resolves to must pass, not just the first."""
    policy = CallbackPolicy((), resolver=Resolver(["93.184.216.34", "10.0.0.7"]))
    with pytest.raises(CallbackRefusedError, match="10.0.0.7"):
        policy.check("http://hooks.example.org/")


def test_listed_networks_and_names_allow_private_addresses() -> None:
    """127.0.0.1, a CIDR and a host name in the list allow what they cover."""
    policy = CallbackPolicy(
        ("127.0.0.1", "10.0.0.0/8", "hooks.lab"), resolver=Resolver(["10.9.9.9"])
    )
    assert policy.check("http://127.0.0.1:9000/x").address == "127.0.0.1"
    assert policy.check("http://anything.lab/x").address == "10.9.9.9"
    assert (
        CallbackPolicy(("hooks.lab",), resolver=Resolver(["192.168.3.3"]))
        .check("http://HOOKS.lab./x")
        .address
        == "192.168.3.3"
    )


def test_with_a_list_unlisted_hosts_are_refused_even_public() -> None:
    """A set allowlist is the whole list: a public address outside it is refused too."""
    policy = CallbackPolicy(("10.0.0.0/8",), resolver=Resolver(["93.184.216.34"]))
    with pytest.raises(CallbackRefusedError, match="not in DMPSEG_CALLBACK_HOSTS"):
        policy.check("http://hooks.example.org/")


def test_an_ip_literal_is_checked_without_a_lookup() -> None:
    """A URL naming an address is judged on that address; the resolver is not asked."""
    resolver = Resolver(["93.184.216.34"])
    with pytest.raises(CallbackRefusedError, match="loopback"):
        CallbackPolicy((), resolver=resolver).check("http://[::1]:8080/x")
    assert resolver.calls == []


def test_a_bad_network_in_the_setting_is_refused_at_start() -> None:
    """DMPSEG_CALLBACK_HOSTS with an impossible CIDR fails when the settings are built."""
    with pytest.raises(pydantic.ValidationError, match="not an IP/CIDR"):
        Settings(callback_hosts="10.0.0.0/33")
    assert Settings(callback_hosts=" 10.0.0.0/8, hooks.lab ").callback_hosts == [
        "10.0.0.0/8",
        "hooks.lab",
    ]


@pytest.mark.anyio
async def test_submission_refuses_a_host_resolving_to_a_private_address(
    make_settings, helpers
) -> None:
    """POST /segmentations with such a callback_url is a 422 naming callback_url."""
    settings = make_settings(callback_secret="s")
    async with helpers.running_app(settings) as client:
        await client.post("/libraries", json={"name": "two", "dof": 2})
        policy = client._transport.app.state.runner.callbacks.policy  # the app's own
        policy.resolver = Resolver(["10.20.30.40"])
        response = await client.post(
            "/segmentations",
            data={"library": "two", "callback_url": "http://hooks.example.org/x"},
            files={"file": ("s.csv", build_sequence_csv(("line",), 61))},
        )
        assert response.status_code == 422
        problem = response.json()
        assert problem["type"].endswith("/callback-host-refused")
        assert "callback_url" in problem["detail"] and "10.20.30.40" in problem["detail"]
        assert (await client.get("/segmentations")).json()["total"] == 0


@pytest.mark.anyio
async def test_a_name_rebound_to_a_private_address_after_submission_is_not_sent(
    make_settings, helpers
) -> None:
    """Public at submission, private when the job ends (DNS rebinding): the callback
    fails as refused, on the address the resolver gave, and nothing is sent."""
    settings = make_settings(callback_secret="s")
    async with helpers.running_app(settings) as client:
        await helpers.import_trained_drawing_library(client)
        resolver = Resolver(["93.184.216.34"], ["10.0.0.5"])
        client._transport.app.state.runner.callbacks.policy.resolver = resolver
        accepted = await client.post(
            "/segmentations",
            data={"library": "draw", "callback_url": "http://hooks.example.org/x"},
            files={"file": ("s.csv", build_sequence_csv(("line",), 62))},
        )
        assert accepted.status_code == 202, accepted.text
        job = await helpers.wait_for_job(client, accepted.headers["location"])
        for _ in range(100):
            job = (await client.get(accepted.headers["location"])).json()
            if job["callback"]["status"] != "pending":
                break
            await asyncio.sleep(0.05)
    assert job["callback"]["status"] == "failed"
    assert job["callback"]["attempts"] == 1
    assert job["callback"]["last_error"].startswith("refused:")
    assert "10.0.0.5" in job["callback"]["last_error"]
    assert resolver.calls == ["hooks.example.org", "hooks.example.org"]
