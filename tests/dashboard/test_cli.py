"""``campaign dashboard`` on the command line: it serves, stops on Ctrl-C, refuses bad options in one line,
and the command line still starts without the web stack."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import urllib.request

import pytest
from typer.testing import CliRunner

from campaign.cli import app
from campaign.dashboard import is_loopback

runner = CliRunner()

PROBE = """
import json, sys
import campaign.cli
sys.argv = ["campaign", *sys.argv[1:]]
try:
    campaign.cli.main()
except SystemExit:
    pass
print(json.dumps(sorted(sys.modules)), file=sys.stderr)
"""
WEB = ("starlette", "uvicorn", "plotly", "jinja2", "campaign.dashboard", "sqlalchemy", "pandas")


def test_the_help_loads_no_web_stack() -> None:
    for argv in (["--help"], ["dashboard", "--help"]):
        done = subprocess.run(
            [sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=120, check=False
        )
        loaded = set(json.loads(done.stderr.strip().splitlines()[-1]))
        assert {m for m in WEB if m in loaded} == set(), argv
        assert "dashboard" in done.stdout
    result = runner.invoke(app, ["dashboard", "--help"])
    assert "127.0.0.1" in result.output and "8080" in result.output and "--cache" in result.output


def test_it_serves_the_store_and_stops_on_ctrl_c(sqlite_store: str, tmp_path) -> None:  # type: ignore[no-untyped-def]
    command = [sys.executable, "-m", "campaign.cli", "dashboard", "--store", sqlite_store, "--port", "0"]
    command += ["--cache", str(tmp_path / "cache")]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # the address, printed once it listens
        assert "(read-only; Ctrl-C stops it)" in line, (
            line,
            proc.stderr.read() if proc.poll() is not None else "",
        )
        url = line.split(" at ", 1)[1].split()[0]
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url + "api/campaigns", timeout=60) as response:
            names = [c["name"] for c in json.load(response)["campaigns"]]
        assert names == ["es_noisy", "es_child", "sweep"]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130  # stopped by Ctrl-C, as every command is
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_bad_options_are_one_line(sqlite_store: str, tmp_path) -> None:  # type: ignore[no-untyped-def]
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    taken = busy.getsockname()[1]
    try:
        cases = [
            (["--port", "70000"], "--port"),
            (["--poll", "0"], "--poll"),
            (["--store", str(tmp_path / "missing.db")], "no store at"),
            (["--port", str(taken)], f"--port: cannot listen on 127.0.0.1:{taken}"),
            (["--host", "no.such.host.invalid"], "--host: cannot listen on 'no.such.host.invalid'"),
        ]
        for args, fragment in cases:
            argv = ["dashboard", *args]
            if "--store" not in args:
                argv += ["--store", sqlite_store]
            result = runner.invoke(app, argv)
            lines = [line for line in result.output.splitlines() if line.strip()]
            assert result.exit_code == 2, (args, result.output)
            assert len(lines) == 1 and lines[0].startswith("error: ") and fragment in lines[0], (args, lines)
    finally:
        busy.close()


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("localhost", True),
        ("::1", True),
        ("[::1]", True),
        ("127.0.0.2", True),
        ("0.0.0.0", False),
        ("::", False),
        ("192.168.1.5", False),
        ("example.org", False),
    ],
)
def test_which_hosts_are_loopback(host: str, loopback: bool) -> None:
    assert is_loopback(host) is loopback
