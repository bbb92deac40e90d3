"""`mastsway campaign run` as a user runs it (a subprocess, the default local Dask cluster) on a
small campaign of four simulated recordings: it fits, maps and stores; run again it does nothing
(per-configuration and joint fits resumed); with one recording replaced it refits that
configuration and exactly the joint fits that include it."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mastsway.identification.synthetic import synthesize_recording

#: the generating kappa2 (N mm/rad) of each configuration, on the grid of SPACE; the rest table 6.1
TRUTH = {(9500.0, 500.0): 2.1e9, (9500.0, 1000.0): 1.8e9, (11000.0, 500.0): 1.8e9, (11000.0, 1000.0): 1.5e9}
SPACE = "[theta1]\nkappa2 = [1.5e9, 1.8e9, 2.1e9]\n"
CAMPAIGN = """[campaign]
name = "small"
sets = ["solver.rtol=1e-4"]
base_parameters = "table-6.1"
[fit]
method = "grid"
space = "space.toml"
markers = ["mast_frame"]
window = 3.0
[maps]
parameters = ["kappa2"]
forms = ["interpolation", "joint"]
degree = 1
"""

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("campaign_command")]


def key(h, m):
    return f"h{h:g}_m{m:g}"


def record(folder: Path, h: float, m: float, seed: int) -> None:
    synthesize_recording(folder / f"{key(h, m)}.tsv", h, m, {"kappa2": TRUTH[h, m]}, ("solver.rtol=1e-8",),
                         noise=0.1, seed=seed, params="table-6.1")


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    folder = tmp_path_factory.mktemp("campaign")
    text = CAMPAIGN
    for h, m in TRUTH:
        record(folder, h, m, seed=int(h + m))
        text += f'[[configuration]]\nheight = {h}\nload = {m}\nmeasurement = "{key(h, m)}.tsv"\n'
    (folder / "space.toml").write_text(SPACE)
    (folder / "c.toml").write_text(text)
    return folder


def campaign_run(folder: Path):
    proc = subprocess.run([sys.executable, "-m", "mastsway.cli", "campaign", "run", str(folder / "c.toml"),
                           "--out", str(folder / "out")], capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    fitted = sorted(line.split()[1].rstrip(":") for line in proc.stdout.splitlines() if line.startswith("fitted "))
    return proc.stdout, fitted


def snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    out = folder / "out"
    return {str(f.relative_to(out)): (f.stat().st_mtime_ns, f.read_bytes())
            for sub in ("fits", "joint") for f in sorted((out / sub).glob("*.json"))}


@pytest.fixture(scope="module")
def first_run(campaign):
    return campaign_run(campaign), snapshot(campaign)


def test_campaign_run_fits_maps_and_stores(campaign, first_run):
    (stdout, fitted), files = first_run
    assert fitted == sorted(key(h, m) for h, m in TRUTH)
    assert f"{len(TRUTH)} configurations -> " in stdout.splitlines()[-1]
    for (h, m), kappa2 in TRUTH.items():
        fit = json.loads((campaign / "out" / "fits" / f"{key(h, m)}.json").read_text())
        assert fit["parameters"]["kappa2"] == kappa2                # the generating grid point
        assert fit["rms"] == pytest.approx(0.1, rel=0.25)           # down to the noise
    assert sorted(f for f in files if f.startswith("joint")) == \
        sorted(["joint/all.json"] + [f"joint/without-{key(h, m)}.json" for h, m in TRUTH])
    table = [ln for ln in (campaign / "out" / "table.md").read_text().splitlines() if ln.startswith("|")]
    assert len(table) == 2 + len(TRUTH)          # header, rule, one row per configuration
    for form in ("interpolation", "joint"):
        assert (campaign / "out" / "maps" / f"{form}.json").is_file()
        assert (campaign / "out" / "maps" / f"{form}.loo.json").is_file()


def test_campaign_run_again_recomputes_nothing(campaign, first_run):
    _, files = first_run
    _, fitted = campaign_run(campaign)
    assert fitted == []
    assert snapshot(campaign) == files          # fits and joint fits untouched, not even rewritten


def test_a_replaced_recording_refits_it_and_the_joint_fits_that_include_it(campaign, first_run):
    before = snapshot(campaign)
    h, m = 11000.0, 500.0
    record(campaign, h, m, seed=99)             # the same test recorded again: other noise
    _, fitted = campaign_run(campaign)
    assert fitted == [key(h, m)]
    after = snapshot(campaign)
    changed = sorted(f for f in after if after[f][1] != before[f][1])
    untouched = sorted(f for f in after if after[f] == before[f])
    assert changed == sorted([f"fits/{key(h, m)}.json", "joint/all.json"]
                             + [f"joint/without-{key(*c)}.json" for c in TRUTH if c != (h, m)])
    assert untouched == sorted([f"fits/{key(*c)}.json" for c in TRUTH if c != (h, m)]
                               + [f"joint/without-{key(h, m)}.json"])
