"""The built-in mast family: topology as data, lift schemes, stable sway at every listed height."""
import warnings

import numpy as np
import pytest

from mastsway.errors import MastswayInputError
from mastsway.model.catalogue import CapacityWarning, allowed_load
from mastsway.model.library import catalogue, mast_names
from mastsway.model.lift import LiftScheme
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import MM, build_system
from mastsway.physics import kernel as K
from mastsway.simulation.modes import natural_modes

TELE = ["duplex-tele-1.6t", "triplex-tele-1.6t"]


def test_catalogue_lists_types_classes_and_heights():
    entries = {e["name"]: e for e in catalogue()}
    assert set(entries) == set(mast_names()) and "triplex-hilo-1.6t" in entries
    assert entries["duplex-tele-1.6t"]["stages"] == 2 and entries["triplex-tele-1.6t"]["stages"] == 3
    for e in entries.values():
        assert e["type"] in ("duplex-tele", "triplex-tele", "triplex-hilo")
        assert all(e["h_min"] <= h <= e["h_max"] for h in e["heights"])


def test_duplex_has_no_middle_guide_and_three_joints():
    model = load_model(None, [], mast="duplex-tele-1.6t")
    assert model.joint_names == ("j1", "j2", "j3")
    assert model.parameter_names == ("kappa1", "kappa2", "kappa3", "c1", "c2", "c3")
    system = build_system(model, 6000.0, 800.0)
    assert list(system.markers) == ["mast_frame", "inner_guide"] and system.ndof == 4
    with pytest.raises(MastswayInputError, match="unknown parameter"):
        load_model(None, ["kappa4=1e9"], mast="duplex-tele-1.6t")


@pytest.mark.parametrize("name", TELE)
def test_tele_carriage_follows_its_chain(name):
    """Fork height from the statics at several heights equals the lift scheme's: the carriage
    chain's constant length makes the carriage rise x_m over the inner stage (model/lift.py),
    so the forks rise h - h_min less the chain's stretch (~0.9 mm; doubled by its pulley)."""
    model = load_model(None, ["clearance.alpha=0"], mast=name)
    lift = LiftScheme.from_data(model.data)
    from mastsway.simulation.checkpoint import SwayCheckpoint

    rises = []
    for h in np.linspace(lift.h_min + 500, lift.h_max, 3):
        system = build_system(model, h, 0.0)
        test = SwayCheckpoint(system)
        pre, _ = test.equilibria(resolve_parameters(model, None, h, 0.0))
        slides = K.motion_values(test.t_unlock, system.km, test.switches)
        km = system.km
        pos = K.point_positions(pre[:system.ndof], slides, km)
        lengths = K.chain_lengths(pos, km)
        i = system.chains.index("carriage")
        stretch = (lengths[i] - km.ch_l0[i]) / MM          # mm
        assert 0.1 < stretch < 5.0                          # taut, a few mm at most
        z = pre[system.n_rot] / MM            # carriage slide along the inner stage, mm
        x_m = lift.strokes(h).x_m
        # slide along the inner stage = the carriage's own stroke x_m minus the chain stretch
        assert abs((x_m - z) - stretch) < 0.2, (h, z, x_m, stretch)
        forks = km.p_frame == system.bodies["forks"]
        assert forks.sum() >= 2
        rise = float((pos[forks, 1] / MM - km.p_xyz[forks, 2] / MM).mean())
        assert 0.0 < (h - lift.h_min) - rise < 2.5 * stretch, (h, rise)     # mm
        rises.append((h, rise))
    # between heights the forks rise exactly as the command (the stretch does not change)
    (h0, r0), *rest = rises
    for h, r in rest:
        assert r - r0 == pytest.approx(h - h0, abs=0.2)


def _first_frequency(name, h, m):
    model = load_model(None, [], mast=name)
    system = build_system(model, h, m)
    return natural_modes(system, resolve_parameters(model, None, h, m)).frequencies[0]


@pytest.mark.parametrize("entry", [e for e in catalogue()], ids=lambda e: e["name"])
def test_stable_equilibrium_and_frequency_falls_with_height(entry):
    """At every Table 1.1 height of the class, loads 0, half and rated: a stable equilibrium
    (``modes`` refuses an unstable one) whose first frequency falls with height.  The rated load
    above the capacity chart's load at a height (docs/catalogue.md) is accepted with its warning:
    the mast must stay stable there too."""
    heights = sorted(entry["heights"])
    for load in (0.0, entry["rated_load"] / 2, entry["rated_load"]):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always", CapacityWarning)
            freqs = np.array([_first_frequency(entry["name"], h, load) for h in heights])
        chart = load_model(None, [], mast=entry["name"]).data["capacity"]["chart"]
        above = [h for h in heights if load > allowed_load(chart, h)]
        assert sum(issubclass(w.category, CapacityWarning) for w in seen) == len(above), (load, above)
        assert np.all(freqs > 0.05)
        assert np.all(np.diff(freqs) < 0), (load, freqs)


def test_a_stage_without_rollers_is_refused(tmp_path):
    from mastsway.model.library import builtin_mast_text

    text = builtin_mast_text("duplex-tele-1.6t")[0]
    lines = [ln for ln in text.splitlines() if not ln.startswith("d_max =")]
    path = tmp_path / "no-rollers.toml"
    path.write_text("\n".join(lines))
    with pytest.raises(MastswayInputError, match=r"no-rollers.toml: joints.j2.rollers = None: a stage needs its rollers"):
        load_model(path)
    path.write_text(text.replace('slide = "stage"', 'slide = "stage"\nrollers = [4407.0, 116.0]', 1))
    assert load_model(path).joint_names == ("j1", "j2", "j3")


def test_bad_topologies_name_the_field():
    with pytest.raises(MastswayInputError, match="joints.j2.child = 'mast_frame': this body already hangs"):
        load_model(None, ["joints.j2.child=mast_frame"])

    with pytest.raises(MastswayInputError, match="unknown body"):
        load_model(None, ['chains.main_left.segments=[[["nobody", 0, 0, 0], ["forks", 0, 0, 1]]]'])
    with pytest.raises(MastswayInputError, match="roller overlap"):
        load_model(None, ["lift.h_max=20000"])
    with pytest.raises(MastswayInputError, match="unknown mast"):
        load_model(None, [], mast="quintuplex")


def test_a_duplex_is_identified_like_a_triplex(tmp_path):
    """Identification knows no fixed parameter count: a 3-joint duplex fit finds its truth."""
    from mastsway.identification.spaces import load_space
    from mastsway.model.parameters import Parameters

    space_file = tmp_path / "space.toml"
    space_file.write_text('fixed = { c1 = 1.0, c2 = 1.0, c3 = 1.0, kappa3 = 5e8 }\n'
                          '[theta1]\nkappa1 = "8e8:2e8:1.6e9"\nkappa2 = "6e8:2e8:1.2e9"\n')
    model = load_model(None, [], mast="duplex-tele-1.6t")
    base = Parameters((1e9, 1e9, 5e8), (1.0, 1.0, 1.0))
    space = load_space(str(space_file), model, 6000.0, 800.0).resolve(base)
    assert space.names == model.parameter_names and space.free == ["kappa1", "kappa2"]
    assert len(list(space.candidates())) == 5 * 4
    with pytest.raises(MastswayInputError, match="kappa4: unknown parameter for this mast"):
        bad = tmp_path / "bad.toml"
        bad.write_text('[theta1]\nkappa4 = "1e9:1e9:2e9"\n')
        load_space(str(bad), model, 6000.0, 800.0).resolve(base)
    from mastsway.identification.batch import to_parameters   # any complete kappa/c dict

    assert to_parameters({**base.as_dict(), "kappa2": 7e8}).kappa == (1e9, 7e8, 5e8)
    with pytest.raises(MastswayInputError, match="missing 'c3'"):
        to_parameters({"kappa1": 1, "kappa2": 1, "kappa3": 1, "c1": 1, "c2": 1})
