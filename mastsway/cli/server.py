"""``mastsway server start|stop|status``: a warm process that runs commands in ~0.1 s.

The server imports the whole command line, loads the compiled kernels of the
built-in masts and the plotting and signal-processing libraries once, then
waits on a Unix socket (:func:`mastsway.runtime.command_socket.socket_path`).  Each request
(from :func:`mastsway.__main__.forward`) carries the arguments, working
folder, environment and the client's stdin/stdout/stderr; the server forks,
and the child takes those over and runs the command as
:func:`mastsway.cli.main` would, then reports its exit code.  A child cannot
change the server: each command starts from the same warm state.  The server
ends after ``--idle`` minutes without a request, on ``mastsway server stop``,
or when its sources or the installed distributions change (a new socket name:
it is simply no longer used).

Only the user who started it can use it: the socket's folder is 0700 and the
user's (checked at start and by every client), and each connection's peer must
run as the same user (``SO_PEERCRED``).  Each command runs in its own process
group with the client's umask and resource limits; when the client's connection
drops before the command ends (the client was killed), the server ends that
process group (SIGTERM, SIGKILL after :data:`KILL_GRACE_S`).
"""
from __future__ import annotations

import json
import math
import os
import resource
import selectors
import signal
import socket
import subprocess
import sys
import time
import traceback
from pathlib import Path

import click

from mastsway.runtime.command_socket import (MAX_MESSAGE, connect, make_private_dir, no_socket_reason, peer_problem,
                                     private_dir_problem, server_key, socket_path)

KILL_GRACE_S = 2.0      #: seconds between SIGTERM and SIGKILL of an abandoned command
REQUEST_TIMEOUT_S = 5.0  #: seconds a client has to send its request after connecting


def warm_up(masts: list[str]) -> None:
    """Import every command and load the kernels a command needs on each mast of ``masts``
    (built-in names; all of them if empty)."""
    import mastsway.cli  # noqa: F401  (every command group)
    import mastsway.measurements.characteristics  # noqa: F401  (simulate's summary)
    import mastsway.plotting  # noqa: F401  (matplotlib)
    from mastsway.case import Case, Mast
    from mastsway.model.library import mast_names

    for name in masts or mast_names():
        mast = Mast.load(mast=name)
        height = mast.model.data["mast"]["heights"][0] if "mast" in mast.model.data else 7000.0
        Case.of(mast, height, 0.0).simulation().run().sway()


def _take_limits(request: dict) -> None:
    """The client's umask and resource limits (one above this process's hard limit stays as
    it is here)."""
    umask = int(request.get("umask", 0o022))
    os.umask(umask)
    from mastsway.files import outputs

    outputs._UMASK = umask                 # read once, at import: in the server
    for name, (soft, hard) in request.get("rlimits", {}).items():
        which = getattr(resource, name, None)
        if isinstance(which, int):
            try:
                resource.setrlimit(which, (soft, hard))
            except (ValueError, OSError):
                pass


def _run_child(conn: socket.socket, request: dict, fds: list[int]) -> None:
    """In the forked child: its own process group, the client's limits, streams, folder and
    environment, then run."""
    os.setpgid(0, 0)
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _take_limits(request)
    for target, fd in enumerate(fds):
        os.dup2(fd, target)
        os.close(fd)
    sys.stdin = open(0, "r", closefd=False)
    sys.stdout = open(1, "w", buffering=1 if os.isatty(1) else -1, closefd=False)
    sys.stderr = open(2, "w", buffering=1, closefd=False)
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    conn.send(json.dumps({"pid": os.getpid()}).encode())
    code = 1
    try:
        from mastsway.cli import main

        main.main(args=request["argv"], prog_name="mastsway", standalone_mode=True)
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
    except KeyboardInterrupt:
        code = 130
    except BaseException:   # what Python would print for an uncaught exception
        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except OSError:
                pass
        try:
            conn.send(json.dumps({"exit": code}).encode())
        finally:
            os._exit(code)


def _log(line: str) -> None:
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {line}", flush=True)


class _Command:
    """A forked command: its process (the leader of its process group) and its client's
    connection, watched for the client's hang-up."""

    def __init__(self, pid: int, conn: socket.socket):
        self.pid, self.conn = pid, conn
        self.killed_at: float | None = None

    def ended(self, wait_s: float = 0.0) -> bool:
        """Whether the leader has ended (and reap it), waiting up to ``wait_s`` seconds."""
        deadline = time.monotonic() + wait_s
        while True:
            try:
                if os.waitpid(self.pid, os.WNOHANG)[0] != 0:
                    return True
            except ChildProcessError:
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)

    def signal_group(self, sig: int) -> None:
        try:
            os.killpg(self.pid, sig)
        except OSError:
            pass


STOP = "stop"   #: what :func:`_accept` returns for a stop request


def _accept(listener: socket.socket, others: list[socket.socket]) -> _Command | str | None:
    """Take one request on ``listener``: its forked command, :data:`STOP` for a stop
    request, None for a refused peer or a malformed request.  ``others``: the connections
    of the running commands (the child closes them)."""
    conn, _ = listener.accept()
    problem = peer_problem(conn)
    if problem:
        _log(f"refused a connection: {problem}")
        conn.close()
        return None
    conn.settimeout(REQUEST_TIMEOUT_S)
    fds: list[int] = []
    try:
        data, fds, _, _ = socket.recv_fds(conn, MAX_MESSAGE, 3)
        request = json.loads(data) if data else {}
        conn.settimeout(None)
    except (OSError, ValueError):
        request = {}
    if not isinstance(request, dict) or request.get("stop") or len(fds) != 3 or "argv" not in request:
        for fd in fds:
            os.close(fd)
        stop = isinstance(request, dict) and request.get("stop")
        if stop:
            conn.send(b'{"stopped": true}')
        conn.close()
        return STOP if stop else None
    pid = os.fork()
    if pid == 0:
        try:
            listener.close()
            for other in others:
                other.close()
            _run_child(conn, request, fds)
        finally:
            os._exit(1)                       # never back into the server's loop (a vanished client)
    try:
        os.setpgid(pid, pid)                  # also here: no race with a hang-up right away
    except OSError:
        pass
    _log(f"pid {pid}: mastsway {' '.join(request['argv'])} (in {request['cwd']})")
    for fd in fds:
        os.close(fd)
    return _Command(pid, conn)


def serve(path: str, idle_s: float, masts: list[str]) -> None:
    """Accept requests on ``path`` until stopped or idle for ``idle_s`` seconds (no command
    running, none asked for); one line per command on stdout (the server's log)."""
    problem = private_dir_problem(Path(path).parent)
    if problem:
        _log(f"not started: socket folder {problem}")
        sys.exit(2)
    warm_up(masts)
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    tmp = f"{path}.{os.getpid()}"
    listener.bind(tmp)
    os.chmod(tmp, 0o600)
    listener.listen(16)
    os.replace(tmp, path)                                # appears only once it accepts
    selector = selectors.DefaultSelector()
    selector.register(listener, selectors.EVENT_READ)
    running: dict[int, _Command] = {}                    # by pid
    last = time.monotonic()
    try:
        while True:
            timeout = 0.2 if running else max(0.0, last + idle_s - time.monotonic())
            for key, _ in selector.select(timeout):
                if key.fileobj is listener:
                    last = time.monotonic()
                    command = _accept(listener, [c.conn for c in running.values()])
                    if command is STOP:
                        return
                    if command is not None:
                        running[command.pid] = command
                        selector.register(command.conn, selectors.EVENT_READ, command)
                    continue
                command = key.data                       # the client hung up (or sent more)
                try:
                    hung_up = command.conn.recv(64) == b""
                except OSError:
                    hung_up = True
                if hung_up:
                    selector.unregister(command.conn)
                    command.conn.close()
                    if not command.ended(wait_s=0.5):     # a client that had its exit code hangs up too
                        _log(f"pid {command.pid}: its client is gone; ending its process group")
                        command.signal_group(signal.SIGTERM)
                        command.killed_at = time.monotonic()
                    else:
                        running.pop(command.pid)
            now = time.monotonic()
            for command in list(running.values()):
                if command.killed_at is not None and now > command.killed_at + KILL_GRACE_S:
                    command.signal_group(signal.SIGKILL)
                    command.killed_at = math.inf
                if command.ended():
                    if command.killed_at is None:
                        selector.unregister(command.conn)
                        command.conn.close()
                    elif command.killed_at != math.inf:
                        command.signal_group(signal.SIGKILL)    # what is left of the group
                    running.pop(command.pid)
                    last = now
            if not running and time.monotonic() > last + idle_s:
                return
    finally:
        listener.close()
        try:
            os.unlink(path)
        except OSError:
            pass


def _ask(path, message: dict) -> dict | None:
    conn, _ = connect(path)
    if conn is None:
        return None
    try:
        socket.send_fds(conn, [json.dumps(message).encode()], [])
        reply = conn.recv(4096)
        return json.loads(reply) if reply else None
    except OSError:
        return None
    finally:
        conn.close()


def _running(path) -> bool:
    conn, _ = connect(path)
    if conn is None:
        return False
    conn.close()
    return True


def _socket_path():
    """The socket path, or the one-line input error saying why there is none."""
    from mastsway.errors import MastswayInputError

    path = socket_path()
    if path is None:
        raise MastswayInputError(f"no command server: {no_socket_reason()}")
    return path


def _open_log(log: Path) -> int:
    """The server's log, truncated, created 0600 without following a link (one line if not)."""
    from mastsway.errors import MastswayInputError

    try:
        fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    except OSError as exc:
        raise MastswayInputError(f"the command server's log {log}: {exc.strerror}"
                                 + (" (a symbolic link: refused)" if os.path.islink(log) else "")) from None
    os.fchmod(fd, 0o600)
    return fd


@click.group()
def server() -> None:
    """A warm command server: while it runs, every mastsway command starts in ~0.1 s
    instead of ~1.5 s (Python, numpy, numba and the kernels stay loaded)."""


@server.command()
@click.option("--idle", "idle", type=float, default=60.0, show_default=True,
              help="Stop after this many minutes without a command.")
@click.option("--timeout", "timeout", type=float, default=600.0, show_default=True,
              help="Seconds to wait for it to be ready (a first start compiles the kernels).")
@click.option("--warm", "warm", multiple=True, metavar="MAST",
              help="Load the kernels of this built-in mast at start (repeatable; default: all).")
def start(idle, timeout, warm):
    """Start the server in the background (returns once it accepts commands)."""
    from mastsway.errors import MastswayInputError

    from mastsway.model.library import mast_names

    for option, value in (("--idle", idle), ("--timeout", timeout)):
        if not (math.isfinite(value) and value > 0):
            raise MastswayInputError(f"{option} {value:g}: must be a finite number > 0 (minutes for --idle, "
                                     f"seconds for --timeout)")
    unknown = [m for m in warm if m not in mast_names()]
    if unknown:
        raise MastswayInputError(f"--warm {unknown[0]}: no such built-in mast (known: {', '.join(mast_names())})")
    path = _socket_path()
    problem = make_private_dir(path.parent)
    if problem:
        raise MastswayInputError(f"the command server's socket folder {problem}")
    if _running(path):
        click.echo(f"mastsway server: already running ({path})")
        return
    log = path.with_suffix(".log")
    out = _open_log(log)
    try:
        proc = subprocess.Popen([sys.executable, "-c", SERVE, str(path), str(idle * 60.0), *warm],
                                stdin=subprocess.DEVNULL, stdout=out, stderr=out, start_new_session=True,
                                env={**os.environ, "MASTSWAY_SERVER": "0"})
    finally:
        os.close(out)
    deadline = time.monotonic() + timeout
    while not _running(path):
        if proc.poll() is not None:
            raise MastswayInputError(f"the command server did not start (see {log})")
        if time.monotonic() > deadline:
            proc.terminate()
            raise MastswayInputError(f"the command server was not ready within {timeout:g} s (see {log})")
        time.sleep(0.05)
    click.echo(f"mastsway server: ready (pid {proc.pid}, {path}, log {log}); stops after {idle:g} min "
               f"idle or with `mastsway server stop`")


@server.command()
def stop():
    """Stop the server of the current sources."""
    path = _socket_path()
    reply = _ask(path, {"stop": True})
    click.echo("mastsway server: stopped" if reply else "mastsway server: not running")


@server.command()
def status():
    """Say whether a server for the current sources is running."""
    path = _socket_path()
    conn, problem = connect(path)
    if conn is not None:
        conn.close()
    state = "running" if conn is not None else f"not usable: {problem}" if problem else "not running"
    click.echo(f"mastsway server: {state} ({path}, sources {server_key()})")


COMMANDS = [server]
#: the server process: socket path, idle seconds, masts to warm
SERVE = "import sys; from mastsway.cli.server import serve; serve(sys.argv[1], float(sys.argv[2]), sys.argv[3:])"
