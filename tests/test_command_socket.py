"""Who the command server's socket lets talk: only the user, in a folder only the user may enter.

Another local user is simulated as root (``setuid`` in a child, ``chown``) where the tests run
as root, else by reporting another uid from :func:`command_socket.peer_uid` / ``os.getuid``.
"""
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import pytest

from mastsway import __main__ as launcher
from mastsway.runtime import command_socket
from mastsway.cli import server

ROOT = os.getuid() == 0
NOBODY = 65534
needs_root = pytest.mark.skipif(not ROOT, reason="a second user id needs root")


@pytest.fixture
def tmp_path():
    """A short private folder per test: under xdist pytest's own tmp_path
    (``.../pytest-N/popen-gw1/test_<name>0``) makes socket paths longer than a Unix socket
    allows, and the launcher then rightly runs without a server."""
    with tempfile.TemporaryDirectory(prefix="ms-", dir="/tmp") as folder:
        yield Path(folder)


@pytest.fixture
def srv(tmp_path, monkeypatch):
    """A private (0700) socket folder for this test, and the socket path in it."""
    folder = tmp_path / "srv"
    folder.mkdir(mode=0o700)
    os.chmod(folder, 0o700)
    monkeypatch.setenv("MASTSWAY_SERVER_DIR", str(folder))
    monkeypatch.delenv("MASTSWAY_SERVER", raising=False)
    return command_socket.socket_path()


class Squatter:
    """Something that listens on ``path`` (in this process) and records what it is sent."""

    def __init__(self, path: Path):
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.listener.bind(str(path))
        self.listener.listen(1)
        self.listener.settimeout(1.5)
        self.connected, self.received = False, b""
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        try:
            conn, _ = self.listener.accept()
        except OSError:
            return
        self.connected = True
        with conn:
            conn.settimeout(3.0)
            try:
                self.received = socket.recv_fds(conn, 1 << 20, 3)[0]
            except OSError:
                pass

    def done(self):
        self.thread.join(timeout=5)
        self.listener.close()
        return self


# a squatter that runs as another user: binds as root, drops to nobody before listening (the
# peer credentials a client sees are those at listen()), then reports the bytes it was sent
SQUATTER = """
import os, socket, sys
s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
s.bind(sys.argv[1])
os.setuid(int(sys.argv[2]))
s.listen(1)
print("listening", flush=True)
s.settimeout(30)
conn, _ = s.accept()
conn.settimeout(10)
try:
    data = socket.recv_fds(conn, 1 << 20, 3)[0]
except OSError:
    data = b""
print(len(data), flush=True)
"""


@needs_root
def test_a_squatter_of_another_user_gets_nothing_and_the_command_runs_here(srv, tmp_path):
    squatter = subprocess.Popen([sys.executable, "-c", SQUATTER, str(srv), str(NOBODY)],
                                stdout=subprocess.PIPE, text=True)
    try:
        assert squatter.stdout.readline().strip() == "listening"
        env = {**os.environ, "SECRET_TOKEN": "s3cret"}
        r = subprocess.run([sys.executable, "-m", "mastsway", "masts"], env=env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=120)
        sent = squatter.communicate(timeout=30)[0].strip()
    finally:
        squatter.kill()
    assert sent == "0"                                       # it was connected to, and sent nothing
    assert r.returncode == 0 and "triplex-hilo-1.6t" in r.stdout      # ran here, in full
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert f"not using the command server: {srv}: the process at the other end runs as uid {NOBODY}" in r.stderr


def test_a_squatter_reported_as_another_uid_is_refused_before_anything_is_sent(srv, monkeypatch, capsys):
    squatter = Squatter(srv)
    monkeypatch.setattr(command_socket, "peer_uid", lambda conn: os.getuid() + 1)
    assert launcher.forward(["masts"]) is None
    squatter.done()
    assert squatter.connected and squatter.received == b""
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"runs as uid {os.getuid() + 1}, not as you" in err


def test_the_launcher_talks_to_a_same_user_peer(srv):
    """The control: the same squatter, seen as this user, is sent the request."""
    squatter = Squatter(srv)
    thread = threading.Thread(target=launcher.forward, args=(["masts"],), daemon=True)
    thread.start()                  # it then waits for a pid that never comes
    squatter.done()
    assert squatter.connected and json.loads(squatter.received)["argv"] == ["masts"]


@pytest.mark.parametrize("how", ["open", "other-owner", "link"])
def test_a_socket_folder_others_may_enter_or_own_is_refused(tmp_path, monkeypatch, capsys, how):
    folder = tmp_path / "srv"
    folder.mkdir()
    if how == "open":
        os.chmod(folder, 0o755)
        expected = f"{folder}: mode 0755 lets others in (must be 0700)"
    elif how == "other-owner":
        os.chmod(folder, 0o700)
        if ROOT:
            os.chown(folder, NOBODY, NOBODY)
            expected = f"{folder}: owned by uid {NOBODY}, not by you (uid 0)"
        else:
            monkeypatch.setattr(os, "getuid", lambda: os.geteuid() + 1)
            expected = f"{folder}: owned by uid {os.geteuid()}, not by you"
    else:
        os.chmod(folder, 0o700)
        (tmp_path / "link").symlink_to(folder)
        folder = tmp_path / "link"
        expected = f"{folder}: not a folder (a link or a file)"
    monkeypatch.setenv("MASTSWAY_SERVER_DIR", str(folder))
    path = command_socket.socket_path()
    squatter = Squatter(path)
    assert command_socket.private_dir_problem(folder).startswith(expected)
    assert launcher.forward(["masts"]) is None
    assert not squatter.done().connected                     # not even connected to
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"not using the command server: socket folder {expected}" in err


def test_a_private_folder_passes_and_is_created_0700(tmp_path):
    folder = tmp_path / "a" / "srv"
    old = os.umask(0)                                      # the widest umask: still 0700
    try:
        assert command_socket.make_private_dir(folder) is None
    finally:
        os.umask(old)
    assert (folder.stat().st_mode & 0o777) == 0o700
    assert command_socket.private_dir_problem(folder) is None
    os.chmod(folder, 0o750)
    assert "mode 0750" in command_socket.make_private_dir(folder)     # never widened or fixed


def test_server_start_refuses_an_open_socket_folder(tmp_path):
    folder = tmp_path / "srv"
    folder.mkdir()
    os.chmod(folder, 0o777)
    env = {**os.environ, "MASTSWAY_SERVER_DIR": str(folder)}
    r = subprocess.run([sys.executable, "-m", "mastsway", "server", "start"], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert f"socket folder {folder}: mode 0777 lets others in" in r.stderr
    assert list(folder.iterdir()) == []                      # no log, no socket


def test_the_server_itself_refuses_a_folder_that_went_open(tmp_path, capsys):
    folder = tmp_path / "srv"
    folder.mkdir(mode=0o700)
    os.chmod(folder, 0o770)
    with pytest.raises(SystemExit) as stop:
        server.serve(str(folder / "server-x.sock"), 1.0, [])    # before warming anything up
    assert stop.value.code == 2
    assert f"not started: socket folder {folder}: mode 0770 lets others in" in capsys.readouterr().out
    assert list(folder.iterdir()) == []


def test_the_server_refuses_a_client_of_another_uid(srv, monkeypatch, capsys):
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    listener.bind(str(srv))
    listener.listen(1)
    client = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    client.connect(str(srv))
    socket.send_fds(client, [json.dumps({"argv": ["masts"], "cwd": "/", "env": {}}).encode()], [0, 1, 2])
    monkeypatch.setattr(command_socket, "peer_uid", lambda conn: os.getuid() + 7)
    with client, listener:
        assert server._accept(listener, []) is None               # nothing forked
        client.settimeout(5)
        try:
            reply = client.recv(4096)
        except ConnectionResetError:                                # closed with the request unread
            reply = b""
        assert reply == b""                                         # hung up on, no pid sent
    assert f"refused a connection: the process at the other end runs as uid {os.getuid() + 7}" \
        in capsys.readouterr().out


def test_a_too_long_socket_path_goes_to_the_runtime_dir_or_nowhere(tmp_path, monkeypatch, capsys):
    deep = tmp_path / ("d" * 60) / ("e" * 60)
    monkeypatch.setenv("MASTSWAY_SERVER_DIR", str(deep))
    runtime = Path("/run/user/4242")                     # only named, not made
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
    path = command_socket.socket_path("0123456789abcdef")
    assert path.parent == runtime / "mastsway" and path.name.startswith("server-0123456789abcdef-")
    monkeypatch.setenv("MASTSWAY_SERVER_DIR", str(deep / "other"))
    assert command_socket.socket_path("0123456789abcdef") != path     # one per folder it stands for
    monkeypatch.delenv("XDG_RUNTIME_DIR")
    assert command_socket.socket_path("0123456789abcdef") is None     # never the temp folder
    assert launcher.forward(["masts"]) is None and capsys.readouterr().err == ""
    monkeypatch.setenv("MASTSWAY_SERVER_DIR", str(tmp_path / "short"))
    assert command_socket.socket_path("0123456789abcdef") == tmp_path / "short" / "server-0123456789abcdef.sock"
    assert not str(command_socket.socket_path()).startswith(tempfile.gettempdir() + "/mastsway-")


def test_server_start_without_a_private_short_path_says_so(tmp_path):
    env = {**os.environ, "MASTSWAY_SERVER_DIR": str(tmp_path / ("d" * 60) / ("e" * 60))}
    env.pop("XDG_RUNTIME_DIR", None)
    r = subprocess.run([sys.executable, "-m", "mastsway", "server", "start"], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "too long for a Unix socket" in r.stderr and "MASTSWAY_SERVER_DIR" in r.stderr


def test_the_server_log_is_not_written_through_a_link(tmp_path):
    folder = tmp_path / "srv"
    folder.mkdir(mode=0o700)
    env = {**os.environ, "MASTSWAY_SERVER_DIR": str(folder)}
    where = subprocess.run([sys.executable, "-c", "from mastsway.runtime.command_socket import socket_path; "
                            "print(socket_path())"], env=env, capture_output=True, text=True, check=True)
    log = Path(where.stdout.strip()).with_suffix(".log")
    target = tmp_path / "precious.txt"
    target.write_text("keep me\n")
    log.symlink_to(target)
    r = subprocess.run([sys.executable, "-m", "mastsway", "server", "start"], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert f"log {log}" in r.stderr and "symbolic link" in r.stderr
    assert target.read_text() == "keep me\n" and log.is_symlink()
    assert not list(folder.glob("*.sock"))


def test_a_new_log_is_created_0600(tmp_path):
    log = tmp_path / "server.log"
    old = os.umask(0)
    try:
        fd = server._open_log(log)
    finally:
        os.umask(old)
    os.close(fd)
    assert log.stat().st_mode & 0o777 == 0o600


def test_the_key_changes_with_a_dependency_version(tmp_path, monkeypatch):
    import numpy

    assert f"numpy-{numpy.__version__}" in command_socket.installed_distributions()
    before = command_socket.server_key()
    assert command_socket.server_key() == before                   # stable when nothing changes
    site = tmp_path / "lib" / "site-packages"
    (site / "numpy-0.0.1.dist-info").mkdir(parents=True)
    monkeypatch.syspath_prepend(str(site))
    first = command_socket.server_key()
    (site / "numpy-0.0.1.dist-info").rename(site / "numpy-0.0.2.dist-info")
    second = command_socket.server_key()
    assert len({before, first, second}) == 3
    (site / "numpy-0.0.2.dist-info").rename(tmp_path / "numpy-0.0.2.dist-info")
    assert command_socket.server_key() == before
