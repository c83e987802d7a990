"""What a campaign file may make ekflow do: listen, connect, and write only where it should."""

from __future__ import annotations

import os
from pathlib import Path

import psutil
import pytest

from ekflow.campaigns import load_campaign
from ekflow.campaigns.clusters import campaign_client
from ekflow.campaigns.schema import ClusterSpec
from ekflow.cli import main

BASE = "name: s\nscene: taylor_green\nparameters: {nx: 8, t_end: 0.01}\nsweep: {grid: {Re: [1.0]}}\n"


def _listening(pids: set[int]) -> set[str]:
    addresses = set()
    for connection in psutil.net_connections(kind="inet"):
        if connection.status == psutil.CONN_LISTEN and connection.pid in pids:
            addresses.add(connection.laddr.ip)
    return addresses


def test_a_local_cluster_listens_on_loopback_only() -> None:
    with campaign_client(ClusterSpec(workers=1), runs=1, retries=0) as (client, _):
        pids = {os.getpid(), *client.run(os.getpid).values()}
        assert client.dashboard_link.startswith("http://127.0.0.1:")
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
        listening = _listening(pids)
    assert listening == {"127.0.0.1"}, listening


BAD_ADDRESSES = [
    ("http://h:8786", "has no scheme of tcp, tls, ucx"),
    ("h:8786", "has no scheme"),
    ("tcp://h", "has no port 1-65535"),
    ("tcp://h:0", "has no port 1-65535"),
    ("tcp://h:70000", "has no port 1-65535"),
    ("tcp://bad_host!:8786", "is not a host name or IP address"),
    ("tcp://:8786", "is not a host name or IP address"),
]


@pytest.mark.parametrize(("address", "words"), BAD_ADDRESSES, ids=[case[0] for case in BAD_ADDRESSES])
def test_a_bad_cluster_address_is_one_line_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture, address: str, words: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(BASE + f"cluster: {{address: '{address}'}}\noutput: {tmp_path / 'out'}\n")
    assert main(["run", str(path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and ": cluster.address: " in error and words in error, error
    assert "allowed: tcp://HOST:PORT, tls://HOST:PORT or ucx://HOST:PORT" in error
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address", ["tcp://10.0.0.1:8786", "tls://sched.example.org:8786", "ucx://[::1]:13337"])
def test_good_cluster_addresses_parse(tmp_path: Path, address: str) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(BASE + f"cluster: {{address: '{address}'}}\n")
    assert load_campaign(path).cluster.address == address


@pytest.mark.parametrize("output", ["../..", "ABSOLUTE", "../sibling"])
def test_an_output_outside_the_file_and_current_folders_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch, output: str
) -> None:
    folder = tmp_path / "campaigns"
    folder.mkdir()
    monkeypatch.chdir(folder)
    elsewhere = tmp_path.parent / f"elsewhere-{tmp_path.name}"  # outside both folders
    path = folder / "s.yaml"
    path.write_text(BASE + f"output: {output.replace('ABSOLUTE', str(elsewhere))}\n")
    assert main(["run", str(path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and f"{path}:5: output: " in error and "--output DIR" in error, error
    assert not elsewhere.exists() and not (tmp_path / "sibling").exists()


def test_output_on_the_command_line_may_be_anywhere_and_tilde_is_home(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "s.yaml"
    path.write_text(BASE + "output: ~/results/s\n")
    assert load_campaign(path).output == home / "results" / "s"  # not a folder named "~"
    path.write_text(BASE + "output: /somewhere/else\n")
    assert load_campaign(path, output=tmp_path.parent / "explicit").output == tmp_path.parent / "explicit"


def test_a_folder_of_someone_elses_files_is_refused_and_left_as_it_was(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    theirs = {"manifest.json": "{}", "campaign.nc": "not ours", "notes.tmp": "draft", ".draft.tmp": "x"}
    for name, text in theirs.items():
        (tmp_path / name).write_text(text)
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "s.yaml"
    path.write_text(BASE + "output: .\n")
    assert main(["run", str(path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "holds files that are not an ekflow campaign's" in error
    assert {name: (tmp_path / name).read_text() for name in theirs} == theirs
    assert sorted(item.name for item in tmp_path.iterdir()) == sorted([*theirs, "s.yaml"])


def test_a_scheduler_address_is_warned_about_as_trusted_code(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    import ekflow.campaigns.clusters as clusters

    def unreachable(*arguments, **options):
        raise OSError("Timed out trying to connect to tcp://10.255.255.1:8786 after 30 s")

    monkeypatch.setattr(clusters, "campaign_client", unreachable)
    path = tmp_path / "s.yaml"
    path.write_text(BASE + f"cluster: {{address: 'tcp://10.255.255.1:8786'}}\noutput: {tmp_path / 'out'}\n")
    assert main(["run", str(path)]) == 1
    error = capsys.readouterr().err.splitlines()
    assert error[0].startswith("warning: cluster.address: the scheduler at tcp://10.255.255.1:8786 is trusted code")
    assert error[1].startswith("ekflow: error: cluster: cannot start or reach it: OSError: Timed out") and len(error) == 2
