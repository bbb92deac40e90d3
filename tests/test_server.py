"""The command server: a warm process runs each command as a fork, exactly as a fresh one would."""
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.xdist_group("server")


def _mastsway(args, env, cwd):
    return subprocess.run([sys.executable, "-m", "mastsway", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=600)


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
