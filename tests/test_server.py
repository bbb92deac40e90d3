"""The command server: a warm process runs each command as a fork, exactly as a fresh one would."""
import os
import re
import resource
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.xdist_group("server")


def _mastsway(args, env, cwd, umask=None):
    return subprocess.run([sys.executable, "-m", "mastsway", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=600,
                          preexec_fn=None if umask is None else lambda: os.umask(umask))


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """A server on a private socket folder (the kernel cache is the session's), for this
    module's tests in file order (the last one stops it)."""
    tmp_path = tmp_path_factory.mktemp("served")
    env = {**os.environ, "MASTSWAY_SERVER_DIR": str(tmp_path / "srv")}
    env.pop("MASTSWAY_SERVER", None)
    started = _mastsway(["server", "start", "--warm", "triplex-hilo-1.6t", "--idle", "5"], env, tmp_path)
    assert started.returncode == 0, started.stderr
    yield env, tmp_path
    _mastsway(["server", "stop"], env, tmp_path)


def _log(tmp_path) -> str:
    return "".join(p.read_text() for p in (tmp_path / "srv").glob("*.log"))


def test_a_served_command_writes_what_a_fresh_process_writes(served):
    env, folder = served
    args = ["simulate", "--height", "9500", "--load", "500", "--params", "table-7.2"]
    here = _mastsway([*args, "--out", "served.csv"], env, folder)
    fresh = _mastsway([*args, "--out", "fresh.csv"], {**env, "MASTSWAY_SERVER": "0"}, folder)
    assert here.returncode == fresh.returncode == 0, here.stderr + fresh.stderr
    assert (folder / "served.csv").read_bytes() == (folder / "fresh.csv").read_bytes()
    assert here.stdout.replace("served.csv", "X") == fresh.stdout.replace("fresh.csv", "X")
    assert "mastsway simulate --height 9500" in _log(folder)      # it was the server that ran it
    assert "fresh.csv" not in _log(folder)


def test_a_bad_input_on_the_server_is_one_line_and_exit_code_2(served):
    env, folder = served
    bad = _mastsway(["simulate", "--height", "-5", "--load", "0", "--out", "x.csv"], env, folder)
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "--height -5" in bad.stderr and "Traceback" not in bad.stderr
    assert "--height -5" in _log(folder) and not (folder / "x.csv").exists()


def test_a_served_command_takes_the_clients_umask(served):
    env, folder = served
    args = ["simulate", "--height", "9500", "--load", "500", "--params", "table-7.2"]
    for umask, mode in ((0o077, 0o600), (0o002, 0o664)):
        r = _mastsway([*args, "--out", f"u{umask:o}.csv"], env, folder, umask=umask)
        assert r.returncode == 0, r.stderr
        assert (folder / f"u{umask:o}.csv").stat().st_mode & 0o777 == mode
    assert "--out u77.csv" in _log(folder) and "--out u2.csv" in _log(folder)     # both served
    assert all(p.stat().st_mode & 0o777 == 0o600 for p in (folder / "srv").glob("*.log"))


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _group(pid: int) -> list[int]:
    """The live processes of process group ``pid``."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pid and fields[0] != "Z":
                found.append(int(entry))
    return found


def test_a_killed_client_stops_its_command_and_its_pool(served):
    """The child runs with the client's limits; SIGKILL of the client ends the child and its
    pool within seconds, and the command writes no result."""
    env, folder = served
    soft = 777
    def limits():
        os.umask(0o027)
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, resource.getrlimit(resource.RLIMIT_NOFILE)[1]))
    client = subprocess.Popen([sys.executable, "-m", "mastsway", "sweep", "--height", "11000", "--load", "1000",
                               "--params", "table-7.2", "--parameter", "kappa1", "--values",
                               "kappa1=3e9:1e6:6e9", "--workers", "2", "--no-progress",
                               "--out", "killed"], env=env, cwd=folder, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, preexec_fn=limits)
    pid = None
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            found = re.findall(r"pid (\d+): mastsway sweep .*--out killed", _log(folder))
            pid = int(found[-1]) if found else None
            if pid and len(_group(pid)) >= 3:           # the command and its two pool workers
                break
            time.sleep(0.1)
        assert pid and len(_group(pid)) >= 3, f"the sweep's pool did not start: {_log(folder)[-2000:]}"
        with open(f"/proc/{pid}/status") as fh:
            assert "Umask:\t0027" in fh.read()
        with open(f"/proc/{pid}/limits") as fh:
            assert re.search(rf"Max open files\s+{soft}\s", fh.read())
        pool = _group(pid)
        client.kill()
        client.wait()
        killed = time.monotonic()
        while any(map(_alive, pool)) and time.monotonic() < killed + 10:
            time.sleep(0.05)
        stopped_in = time.monotonic() - killed
        assert not any(map(_alive, pool)), f"still running {stopped_in:.1f} s after the client was killed"
        assert stopped_in < 5
    finally:
        client.kill()
        if pid and _group(pid):
            os.killpg(pid, signal.SIGKILL)
    assert f"pid {pid}: its client is gone; ending its process group" in _log(folder)
    assert not (folder / "killed" / "sweep.json").exists()


def test_after_stop_commands_run_in_their_own_process(served):
    env, folder = served
    assert "running" in _mastsway(["server", "status"], env, folder).stdout
    assert _mastsway(["server", "stop"], env, folder).stdout.strip() == "mastsway server: stopped"
    assert not list((folder / "srv").glob("*.sock"))
    after = _mastsway(["masts"], env, folder)
    assert after.returncode == 0 and "triplex-hilo-1.6t" in after.stdout
    assert "mastsway masts" not in _log(folder)
    assert "not running" in _mastsway(["server", "status"], env, folder).stdout


@pytest.mark.parametrize("args, fragment", [
    (["--warm", "quadruplex"], "--warm quadruplex"),
    (["--idle", "nan"], "--idle nan"),
    (["--idle", "-1"], "--idle -1"),
    (["--timeout", "inf"], "--timeout inf"),
])
def test_bad_start_options_are_refused_before_anything_starts(tmp_path, args, fragment):
    env = {**os.environ, "MASTSWAY_SERVER_DIR": str(tmp_path / "srv")}
    r = _mastsway(["server", "start", *args], env, tmp_path)
    assert r.returncode == 2 and fragment in r.stderr and r.stderr.count("\n") == 1
    assert "Traceback" not in r.stderr and not (tmp_path / "srv").exists()
