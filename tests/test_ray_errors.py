"""The Ray backend where a cluster cannot be used: the error says at once what was wrong and what to do, instead of
Ray retrying an unreachable head for minutes or a traceback about its authentication token."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from goalbench.replication import cli

ray = pytest.importorskip("ray")


def replicate_on_ray(address: str, out: Path) -> int:
    smoke = ("fig-2.1", "--scale", "smoke", "--seeds", "1", "--jobs", "1", "--no-recordings")
    return cli.main([*smoke, "--backend", "ray", "--address", address, "--out", str(out)])


@pytest.fixture
def ray_init_calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Ray's connection, replaced by one that records the address and refuses the token, as a head with token
    authentication does for a machine without its token."""
    calls: list[str] = []

    def refuse(address: str, **_: object) -> None:
        calls.append(address)
        raise ray.exceptions.AuthenticationError("Authentication token is missing or incorrect")

    monkeypatch.setattr(ray, "init", refuse)
    return calls


@pytest.fixture
def listening_address() -> Iterator[str]:
    with socket.create_server(("127.0.0.1", 0)) as server:
        yield f"127.0.0.1:{server.getsockname()[1]}"


def closed_address() -> str:
    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
    return f"127.0.0.1:{port}"  # closed when the with ends: nothing listens there


def test_an_address_nothing_listens_at_is_refused_before_ray_is_asked(tmp_path, ray_init_calls, capsys):
    address = closed_address()
    assert replicate_on_ray(address, tmp_path / "o") == 2
    error = capsys.readouterr().err
    assert f"--address {address}: no Ray cluster answers there" in error
    assert f"ray start --head --port {address.rsplit(':', 1)[1]}" in error
    assert ray_init_calls == []


def test_an_address_without_a_port_says_which_forms_are_valid(tmp_path, ray_init_calls, capsys):
    assert replicate_on_ray("127.0.0.1", tmp_path / "o") == 2
    assert "--address '127.0.0.1': expected HOST:PORT" in capsys.readouterr().err
    assert ray_init_calls == []


def test_a_refused_token_says_where_the_token_goes(tmp_path, ray_init_calls, listening_address, capsys):
    assert replicate_on_ray(listening_address, tmp_path / "o") == 2
    error = capsys.readouterr().err
    assert f"the Ray cluster at {listening_address} did not accept this machine" in error
    for where in ("`ray get-auth-token`", "~/.ray/auth_token", "RAY_AUTH_TOKEN ", "RAY_AUTH_TOKEN_PATH"):
        assert where in error
    assert ray_init_calls == [listening_address]
