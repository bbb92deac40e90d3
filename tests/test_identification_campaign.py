"""The campaign fit the identification package provides to ``mastsway campaign run``."""
import pytest

from mastsway.campaign.fitting import fit_configuration, store_path
from mastsway.identification.synthetic import synthesize_recording
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters

SETS = ["solver.rtol=1e-4"]
H, M = 11000.0, 1000.0


@pytest.mark.slow
def test_fit_configuration_fits_a_campaign_entry_from_its_recording(tmp_path):
    truth = resolve_parameters(load_model(None, SETS), "table-7.2", H, M).as_dict()
    (tmp_path / "rec").mkdir()
    # seed 0, as `mastsway synth` writes it (the release detector of the measurement
    # pipeline fails on some other noise realisations of this test: reported)
    synthesize_recording(tmp_path / "rec" / "h11.tsv", H, M, truth, SETS, seed=0)
    (tmp_path / "space.toml").write_text('kappa1 = "3e9..6e9"\nkappa2 = "1.2e9..5e9"\n')
    (tmp_path / "camp.toml").write_text(
        '[campaign]\nsets = ["solver.rtol=1e-4", "kappa1=3.5e9", "kappa2=2.4e9"]\n'
        'base_parameters = "table-7.2"\n'
        '[fit]\nmethod = "refine"\nspace = "space.toml"\nmarkers = ["mast_frame", "inner_guide"]\n'
        'window = 3.0\n[maps]\nparameters = ["kappa1", "kappa2"]\n'
        f'[[configuration]]\nheight = {H}\nload = {M}\nmeasurement = "rec/h11.tsv"\n'
        'markers = { mast_frame = "Mast frame", inner_guide = "Inner guide" }\n')
    row = fit_configuration(str(tmp_path / "camp.toml"), "h11000_m1000")
    assert (row["key"], row["height"], row["load"]) == ("h11000_m1000", H, M)
    # from the start of the base set with kappa1, kappa2 overridden by the campaign's
    # sets, the measurement's own values (Table 7.2) come back; the others stay
    for name in ("kappa1", "kappa2"):
        assert row["parameters"][name] == pytest.approx(truth[name], rel=0.01)
        lo, hi = row["intervals"][name]
        assert lo < row["parameters"][name] < hi
    assert row["parameters"]["kappa3"] == truth["kappa3"] and set(row["intervals"]) == {"kappa1", "kappa2"}
    assert row["rms"] < 0.5 and row["evaluations"] > 3
    assert store_path(tmp_path / "camp.toml", "h11000_m1000").exists()


@pytest.mark.slow
def test_the_campaign_screen_setting_reaches_the_grid_and_leaves_its_result(tmp_path):
    """[fit] screen = 0 runs the exhaustive grid, the default screens it: the same best
    candidate and J, but the screened fit adds one short simulation per candidate and
    simulates only some in full (its evaluations count both)."""
    truth = resolve_parameters(load_model(None, SETS), "table-7.2", H, M).as_dict()
    (tmp_path / "rec").mkdir()
    synthesize_recording(tmp_path / "rec" / "h11.tsv", H, M, truth, SETS, seed=0)
    (tmp_path / "space.toml").write_text("kappa1 = [2e9, 4e9, 8e9]\nkappa2 = [0.6e9, 1.8e9, 5.4e9]\n")
    rows = {}
    for screen in (0.0, 1.0):
        folder = tmp_path / f"screen{screen:g}"
        folder.mkdir()
        (folder / "camp.toml").write_text(
            '[campaign]\nsets = ["solver.rtol=1e-4"]\nbase_parameters = "table-7.2"\n'
            f'[fit]\nmethod = "grid"\nspace = "../space.toml"\nmarkers = ["mast_frame"]\nscreen = {screen}\n'
            '[maps]\nparameters = ["kappa1", "kappa2"]\n'
            f'[[configuration]]\nheight = {H}\nload = {M}\nmeasurement = "../rec/h11.tsv"\n'
            'markers = { mast_frame = "Mast frame" }\n')
        rows[screen] = fit_configuration(str(folder / "camp.toml"), "h11000_m1000")
    exhaustive, screened = rows[0.0], rows[1.0]
    assert screened["parameters"] == exhaustive["parameters"]
    assert screened["criterion"] == exhaustive["criterion"]
    # the exhaustive grid: 9 simulations in full (plus those of the intervals at the best); the
    # screened one adds 9 screening simulations and does at least one fewer in full
    assert exhaustive["evaluations"] < screened["evaluations"] < exhaustive["evaluations"] + 9
