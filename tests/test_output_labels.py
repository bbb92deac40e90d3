"""Text outputs say which parameter set made them; static names its joints."""
from click.testing import CliRunner

from mastsway.cli import main


def _run(args):
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    return result.stdout


def test_static_and_modes_name_the_parameter_set_and_the_joints():
    text = _run(["static", "--height", "11000", "--load", "1000", "--params", "table-7.2"])
    assert text.splitlines()[0] == "equilibria h = 11000 mm, load = 1000 kg, parameters table-7.2 of triplex-hilo-1.6t"
    rows = [line for line in text.splitlines() if line[:1] == "j" and line[1:2].isdigit()]
    assert [r.split()[0] + " " + r.split()[1] for r in rows] == [
        "j1 (reach_carriage-mast_frame)", "j2 (mast_frame-middle_guide)", "j3 (middle_guide-inner_guide)",
        "j4 (inner_guide-forks)"]
    assert all(float(r.split()[2]) > 0 and float(r.split()[3]) > float(r.split()[2]) for r in rows)
    default = _run(["static", "--height", "11000", "--load", "1000"])
    assert "parameters table-6.1 of triplex-hilo-1.6t" in default.splitlines()[0]
    assert default.split("joint")[1] != text.split("joint")[1]          # other parameters, other angles
    modes = _run(["modes", "--mast", "duplex-tele-1.6t", "--height", "6000", "--load", "800",
                  "--set", "kappa1=2e9"])
    assert modes.splitlines()[0].endswith("parameters table-6.1 with kappa1=2e+09 of duplex-tele-1.6t")


def test_simulate_names_the_parameter_set(tmp_path):
    text = _run(["simulate", "--height", "9500", "--load", "500", "--params", "table-7.2",
                 "--out", str(tmp_path / "s.csv")])
    assert "h = 9500 mm, load = 500 kg, parameters table-7.2 of triplex-hilo-1.6t" in text.splitlines()[0]


def test_table_7_2_between_rows_lists_the_rows():
    result = CliRunner().invoke(main, ["static", "--height", "10000", "--load", "1000", "--params", "table-7.2"])
    assert result.exit_code == 2
    assert "no entry for height=10000 mm" in result.stderr and "9500 mm/1000 kg, 11000 mm/500 kg" in result.stderr
