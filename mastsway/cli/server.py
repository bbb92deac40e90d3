"""``mastsway server start|stop|status``: a warm process that runs commands in ~0.1 s.

The server imports the whole command line, loads the compiled kernels of the
built-in masts and the plotting and signal-processing libraries once, then
waits on a Unix socket (:func:`mastsway.command_socket.socket_path`).  Each request
(from :func:`mastsway.launcher.forward`) carries the arguments, working
folder, environment and the client's stdin/stdout/stderr; the server forks,
and the child takes those over and runs the command as
:func:`mastsway.cli.main` would, then reports its exit code.  A child cannot
change the server: each command starts from the same warm state.  The server
ends after ``--idle`` minutes without a request, on ``mastsway server stop``,
or when its sources change (a new socket name: it is simply no longer used).
"""
from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
import traceback

import click

from mastsway.command_socket import MAX_MESSAGE, server_key, socket_path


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


def _run_child(conn: socket.socket, request: dict, fds: list[int]) -> None:
    """In the forked child: take over the client's streams, folder and environment, run."""
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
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


def serve(path: str, idle_s: float, masts: list[str]) -> None:
    """Accept requests on ``path`` until stopped or idle for ``idle_s`` seconds; one line per
    command on stdout (the server's log)."""
    warm_up(masts)
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)         # children are reaped by the kernel
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    tmp = f"{path}.{os.getpid()}"
    listener.bind(tmp)
    os.chmod(tmp, 0o600)
    listener.listen(16)
    os.replace(tmp, path)                                # appears only once it accepts
    listener.settimeout(idle_s)
    try:
        while True:
            try:
                conn, _ = listener.accept()
            except socket.timeout:
                return
            with conn:
                data, fds, _, _ = socket.recv_fds(conn, MAX_MESSAGE, 3)
                request = json.loads(data) if data else {}
                if request.get("stop") or len(fds) != 3:
                    for fd in fds:
                        os.close(fd)
                    if request.get("stop"):
                        conn.send(b'{"stopped": true}')
                        return
                    continue
                pid = os.fork()
                if pid == 0:
                    listener.close()
                    _run_child(conn, request, fds)
                print(f"{time.strftime('%Y-%m-%d %H:%M:%S')} pid {pid}: mastsway "
                      f"{' '.join(request['argv'])} (in {request['cwd']})", flush=True)
                for fd in fds:
                    os.close(fd)
    finally:
        listener.close()
        try:
            os.unlink(path)
        except OSError:
            pass


def _ask(path, message: dict) -> dict | None:
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        conn.connect(str(path))
        socket.send_fds(conn, [json.dumps(message).encode()], [])
        reply = conn.recv(4096)
        return json.loads(reply) if reply else None
    except OSError:
        return None
    finally:
        conn.close()


def _running(path) -> bool:
    if not path.exists():
        return False
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        conn.connect(str(path))
        return True
    except OSError:
        return False
    finally:
        conn.close()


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
    path = socket_path()
    if _running(path):
        click.echo(f"mastsway server: already running ({path})")
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    log = path.with_suffix(".log")
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-c", SERVE, str(path), str(idle * 60.0), *warm],
                                stdin=subprocess.DEVNULL, stdout=out, stderr=out, start_new_session=True,
                                env={**os.environ, "MASTSWAY_SERVER": "0"})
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
    path = socket_path()
    reply = _ask(path, {"stop": True}) if path.exists() else None
    click.echo("mastsway server: stopped" if reply else "mastsway server: not running")


@server.command()
def status():
    """Say whether a server for the current sources is running."""
    path = socket_path()
    click.echo(f"mastsway server: {'running' if _running(path) else 'not running'} ({path}, "
               f"sources {server_key()})")


COMMANDS = [server]
#: the server process: socket path, idle seconds, masts to warm
SERVE = "import sys; from mastsway.cli.server import serve; serve(sys.argv[1], float(sys.argv[2]), sys.argv[3:])"
