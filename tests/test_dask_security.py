"""The local Dask cluster mastsway starts admits only its own credentials and serves no pages
unless asked; remote schedulers: tls:// from Dask's configuration, tcp:// with a warning."""
import json
import os
import shlex
import shutil
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import click
import psutil
import pytest
from click.testing import CliRunner

from mastsway.cli.options import dashboard_option
from mastsway.errors import MastswayInputError
from mastsway.identification import cluster
from dask_cluster import DASK, free_port, isolated, wait_port

# another local user's attempts on each address: no TLS (tcp://); TLS without a certificate and
# without checking the server's ("anonymous"); a certificate of its own, the server's unchecked
# ("forged"); credentials of its own ("other"); and (the control) the cluster's own credentials,
# read from the files given
INTRUDER = """
import asyncio, json, ssl, sys
from distributed.comm import connect
from distributed.security import Security

addresses = json.loads(sys.argv[1])
own = Security(tls_ca_file=sys.argv[2], tls_client_cert=sys.argv[3], tls_client_key=sys.argv[4],
               require_encryption=True)
other = Security.temporary()

def forged_context():
    import tempfile, os
    folder = tempfile.mkdtemp()
    for name, pem in (("cert", other.tls_client_cert), ("key", other.tls_client_key)):
        with open(os.path.join(folder, name), "w") as fh:
            fh.write(pem)
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE
    ctx.load_cert_chain(os.path.join(folder, "cert"), os.path.join(folder, "key"))
    return {"ssl_context": ctx}

async def attempt(address, security):
    if security == "plain":
        address, args = address.replace("tls://", "tcp://"), {}
    elif security == "anonymous":
        ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
        ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE
        args = {"ssl_context": ctx}
    elif security == "forged":
        args = forged_context()
    else:
        args = security.get_connection_args("client")
    try:
        comm = await connect(address, timeout=5, **args)
        await comm.write({"op": "identity"})
        reply = await asyncio.wait_for(comm.read(), 5)
        await comm.close()
        return "in: " + reply["type"]
    except Exception as exc:
        return type(exc).__name__

async def main():
    return {name: [await attempt(a, s) for a in addresses]
            for name, s in (("plain", "plain"), ("anonymous", "anonymous"), ("forged", "forged"),
                            ("other", other), ("own", own))}

print(json.dumps(asyncio.run(main())))
"""


def _listening(process: psutil.Process) -> list[str]:
    return [c.laddr.ip for c in process.net_connections("inet") if c.status == psutil.CONN_LISTEN]


def _status(url: str) -> int:
    try:
        return urllib.request.urlopen(url, timeout=10).status
    except urllib.error.HTTPError as exc:
        return exc.code


@isolated  # its own interpreter: distributed's event-loop state is per process
def test_the_local_cluster_admits_only_its_own_credentials_and_serves_no_pages(tmp_path):
    with cluster.dask_client("local", n_workers=1) as client:
        info = client.scheduler_info()
        workers = list(info["workers"])
        addresses = [info["address"], *workers, *(w["nanny"] for w in info["workers"].values())]
        assert len(addresses) == 3 and all(a.startswith("tls://127.0.0.1:") for a in addresses)
        files = []
        for name, pem in (("ca", client.security.tls_ca_file), ("cert", client.security.tls_client_cert),
                          ("key", client.security.tls_client_key)):
            (tmp_path / name).write_text(pem)
            files.append(str(tmp_path / name))
        r = subprocess.run([sys.executable, "-c", INTRUDER, json.dumps(addresses), *files],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr[-3000:]
        tried = json.loads(r.stdout)
        assert [t.split(":")[0] for t in tried["own"]] == ["in"] * 3, tried       # the control gets in
        assert not any(t.startswith("in") for name in ("plain", "anonymous", "forged", "other")
                       for t in tried[name]), tried
        # no dashboard: the HTTP server Dask starts anyway serves nothing, on 127.0.0.1 only
        port = info["services"]["dashboard"]
        for page in ("status", "info/main/workers.html", "json/counts.json", "health", "metrics"):
            assert _status(f"http://127.0.0.1:{port}/{page}") == 404, page
        me = psutil.Process()
        for process in (me, *me.children(recursive=True)):
            assert set(_listening(process)) <= {"127.0.0.1"}, process.cmdline()
        assert sum(len(_listening(p)) for p in me.children(recursive=True)) >= 1    # the worker's


@isolated  # its own interpreter: distributed's event-loop state is per process
def test_a_dashboard_when_asked_for_on_127_0_0_1():
    shown = []
    with cluster.dashboard(shown.append), cluster.dask_client("local", n_workers=1) as client:
        port = client.scheduler_info()["services"]["dashboard"]
        assert shown == [f"http://127.0.0.1:{port}/status"]
        assert _status(f"http://127.0.0.1:{port}/info/main/workers.html") == 200
        assert _status(f"http://127.0.0.1:{port}/health") == 200
        bound = [c.laddr.ip for c in psutil.Process().net_connections("inet")
                 if c.status == psutil.CONN_LISTEN and c.laddr.port == port]
        assert bound == ["127.0.0.1"]
    assert cluster._show_dashboard is None                   # only inside dashboard()


def test_the_dashboard_option_asks_for_it_only_when_given():
    seen = []

    @click.command()
    @dashboard_option
    def command():
        seen.append(cluster._show_dashboard is not None)

    assert CliRunner().invoke(command, ["--dashboard"]).exit_code == 0
    assert CliRunner().invoke(command, []).exit_code == 0
    assert seen == [True, False] and cluster._show_dashboard is None


def test_fit_sweep_sensitivity_and_campaign_offer_dashboard():
    from mastsway.cli import main

    for args in (["fit"], ["sweep"], ["sensitivity"], ["campaign", "run"]):
        r = CliRunner().invoke(main, [*args, "--help"])
        assert r.exit_code == 0 and "--dashboard" in r.output and "127.0.0.1" in r.output, args


def _refuse(calls):
    def client(address, timeout):
        calls.append(address)
        raise OSError("refused")
    return client


def test_a_plain_tcp_scheduler_is_warned_about(monkeypatch):
    import distributed

    monkeypatch.setattr(distributed, "Client", _refuse([]))
    with pytest.warns(cluster.UnauthenticatedSchedulerWarning, match="tcp://10.0.0.9:8786: plain tcp:// is "
                      "neither authenticated nor encrypted"):
        with pytest.raises(MastswayInputError, match="no Dask scheduler answered"):
            with cluster.dask_client("tcp://10.0.0.9:8786", connect_timeout=0.1):
                pass


def test_a_tls_scheduler_without_credentials_in_dask_config_is_one_line(monkeypatch):
    import dask
    import distributed

    calls = []
    monkeypatch.setattr(distributed, "Client", _refuse(calls))
    with dask.config.set({"distributed.comm.tls.ca-file": None, "distributed.comm.tls.client.cert": None}):
        with pytest.raises(MastswayInputError, match=r"^--scheduler tls://h:1: Dask's configuration has no "
                           r"distributed.comm.tls.ca-file \(set .*DASK_DISTRIBUTED__COMM__TLS__CA_FILE"):
            with cluster.dask_client("tls://h:1"):
                pass
    assert calls == []                                       # nothing was tried
    with dask.config.set({"distributed.comm.tls.ca-file": "ca.pem", "distributed.comm.tls.client.cert": "c.pem"}):
        with pytest.raises(MastswayInputError, match="no Dask scheduler answered"):
            with cluster.dask_client("tls://h:1"):
                pass
    assert calls == ["tls://h:1"]                              # configured: tried


DOC = Path(__file__).resolve().parents[1] / "docs" / "security.md"


def _doc_commands() -> list[list[str]]:
    """The commands of security.md's TLS example, one argv per line."""
    text = DOC.read_text().split("## A remote scheduler over TLS", 1)[1]
    block = text.split("```bash\n", 1)[1].split("```", 1)[0]
    return [shlex.split(line) for line in block.splitlines() if line.strip()]


@pytest.mark.slow
@pytest.mark.skipif(DASK is None or shutil.which("openssl") is None,
                    reason="needs the `dask` command and openssl")
def test_the_documented_tls_scheduler_runs_a_sweep(tmp_path):
    port = str(free_port())
    commands = [[a.replace("8786", port) for a in argv] for argv in _doc_commands()]
    assert [c[0] for c in commands] == ["openssl", "dask", "dask", "export", "mastsway"]
    env = {**os.environ, "MASTSWAY_SERVER": "0"}
    subprocess.run(commands[0], cwd=tmp_path, check=True, capture_output=True, timeout=60)
    sweep = [sys.executable, "-m", "mastsway", *commands[4][1:], "--no-progress"]
    refused = subprocess.run(sweep, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and "has no distributed.comm.tls.ca-file" in refused.stderr   # no config
    procs = [subprocess.Popen([DASK, *argv[1:]], cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True) for argv in commands[1:3]]
    try:
        wait_port(int(port), timeout=60)
        env.update(a.split("=", 1) for a in commands[3][1:])
        r = subprocess.run(sweep, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "3 simulations" in r.stderr and (tmp_path / "tls-sweep" / "sweep.csv").exists()
