"""Every ``mastsway ...`` command in README.md and docs/*.md runs as written.

Each document's fenced ```bash blocks are run in order, in one temporary folder holding a copy
of examples/ (commands use each other's files, as a reader would), through a ``mastsway`` on
PATH that runs this checkout.  A command fails the test when it exits non-zero or writes a
traceback.  In a ``&&`` chain only the ``mastsway`` parts run (``pip install``, ``pytest``
are the set-up, not the manual).  ``mastsway tune`` serves until stopped: it passes when it
prints its URL.  A block opts out only with the marker comment

    <!-- doc-test: skip (the reason) -->

on the line before its fence (each such block is listed in the test's output).
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP = re.compile(r"<!--\s*doc-test:\s*skip\b.*-->")
FENCE = re.compile(r"^```(\w*)\s*$")
#: seconds one documented command may take on this 2-core machine (shared with the suite)
COMMAND_LIMIT = 600
SERVING = ("tune",)   #: commands that serve until stopped


def documents() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def bash_blocks(text: str) -> list[tuple[int, list[str], bool]]:
    """(line number, command lines, skipped) of each ```bash block; a line ending in a
    backslash continues on the next."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, body, i = i + 1, [], i + 1
        while i < len(lines) and not FENCE.match(lines[i]):
            body.append(lines[i])
            i += 1
        i += 1
        if m.group(1) not in ("bash", "sh", "shell", "console"):
            continue
        skipped = start >= 2 and SKIP.search(lines[start - 2]) is not None
        commands, current = [], ""
        for line in body:
            current += line.strip() if current else line.rstrip()
            if current.endswith("\\"):
                current = current[:-1].rstrip() + " "
                continue
            if current.strip():
                commands.append(current.strip())
            current = ""
        blocks.append((start, commands, skipped))
    return blocks


def mastsway_commands(line: str) -> list[str]:
    """The ``mastsway`` parts of a command line (a ``&&`` chain's others are set-up)."""
    return [part.strip() for part in line.split("&&") if part.strip().startswith("mastsway ")
            or part.strip() == "mastsway"]


@pytest.fixture(scope="module")
def bin_dir(tmp_path_factory):
    """A folder with a ``mastsway`` that runs this checkout (its launcher, as installed)."""
    folder = tmp_path_factory.mktemp("bin")
    script = folder / "mastsway"
    script.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m mastsway "$@"\n')
    script.chmod(0o755)
    return folder


def _environment(bin_dir: Path, work: Path) -> dict:
    env = dict(os.environ)
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    # a command server of the docs' own: a short folder, so that the socket path never falls
    # back to one shared with other runs (and `server stop` stops only this one)
    env["MASTSWAY_SERVER_DIR"] = tempfile.mkdtemp(prefix="mastsway-doc-")
    env.pop("MASTSWAY_SERVER", None)
    return env


def _serve(command: str, cwd: Path, env: dict) -> str:
    """Start a serving command, wait for its URL, stop it; '' if it served, else why not."""
    proc = subprocess.Popen(["bash", "-c", f"exec {command}"], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    seen, deadline = [], time.monotonic() + 180
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            seen.append(line)
            if "http://127.0.0.1:" in line:
                return ""
        return "".join(seen[-20:]) or f"exit {proc.poll()}"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def _run_document(doc: Path, work: Path, env: dict) -> list[str]:
    """Run the document's commands in ``work``; the failures (one paragraph each)."""
    failures, skipped = [], []
    for start, lines, skip in bash_blocks(doc.read_text()):
        if skip:
            skipped.append(start)
            continue
        for line in lines:
            for command in mastsway_commands(line):
                where = f"{doc.name}:{start}: {command}"
                began = time.monotonic()
                if command.split()[1:2] and command.split()[1] in SERVING:
                    why = _serve(command, work, env)
                    if why:
                        failures.append(f"{where}\n  did not serve:\n{why}")
                    continue
                try:
                    done = subprocess.run(["bash", "-c", command], cwd=work, env=env, text=True,
                                          capture_output=True, timeout=COMMAND_LIMIT, check=False)
                except subprocess.TimeoutExpired:
                    failures.append(f"{where}\n  still running after {COMMAND_LIMIT} s")
                    continue
                output = done.stdout + done.stderr
                if done.returncode or "Traceback" in output:
                    failures.append(f"{where}\n  exit {done.returncode}:\n{output[-3000:]}")
                print(f"{time.monotonic() - began:6.1f} s  {where}", file=sys.stderr)
    if skipped:
        print(f"{doc.name}: blocks at lines {skipped} opted out (doc-test: skip)", file=sys.stderr)
    return failures


@pytest.mark.slow
@pytest.mark.parametrize("doc", documents(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_documented_command_runs(doc, bin_dir, tmp_path):
    work = tmp_path / "w"
    work.mkdir()
    shutil.copytree(ROOT / "examples", work / "examples")
    env = _environment(bin_dir, work)
    try:
        failures = _run_document(doc, work, env)
    finally:
        subprocess.run([str(bin_dir / "mastsway"), "server", "stop"], cwd=work, env=env,
                       capture_output=True, timeout=60, check=False)
        shutil.rmtree(env["MASTSWAY_SERVER_DIR"], ignore_errors=True)
    assert not failures, "\n\n".join(failures)


def test_blocks_are_found_and_only_marked_blocks_opt_out():
    """The parser sees the README's commands (continuations joined, && chains split) and a
    skip marker only on the line before a fence."""
    text = ("```bash\npython3 -m pip install . && mastsway simulate --height 1 \\\n    --load 2\n```\n"
            "<!-- doc-test: skip (serves) -->\n```bash\nmastsway tune x\n```\n"
            "<!-- doc-test: skip -->\n\n```bash\nmastsway masts\n```\n```toml\nmastsway = 1\n```\n")
    blocks = bash_blocks(text)
    assert [(b[1], b[2]) for b in blocks] == [
        (["python3 -m pip install . && mastsway simulate --height 1 --load 2"], False),
        (["mastsway tune x"], True), (["mastsway masts"], False)]
    assert mastsway_commands(blocks[0][1][0]) == ["mastsway simulate --height 1 --load 2"]
    assert mastsway_commands("python3 -m pytest -n 2 -q") == []
    readme = [c for _, lines, skip in bash_blocks((ROOT / "README.md").read_text()) if not skip
              for line in lines for c in mastsway_commands(line)]
    assert any(c.startswith("mastsway simulate --height 11000 --load 1000 --params table-7.2") for c in readme)
    assert any(c.startswith("mastsway fit m11.tsv --height 11000") for c in readme)       # the tour
    workflow = [c for _, lines, skip in bash_blocks((ROOT / "docs" / "workflow.md").read_text()) if not skip
                for line in lines for c in mastsway_commands(line)]
    assert any(c.startswith("mastsway sensitivity --height 11000 --load 1000") for c in workflow)
