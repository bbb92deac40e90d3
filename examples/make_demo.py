"""Build the shipped demo campaign ``examples/demo_campaign/`` (issue 5).

Nine synthetic QTM recordings of the Table 5.1 matrix (7, 9.5, 11 m x 0, 500,
1000 kg), each simulated at known parameters ("the truth") and written by
:func:`mastsway.measurements.synth.write_synthetic_recording` (capture-frame
offset and rotation, 0.1 mm noise, short gaps; the whole script integrated at
rtol 1e-8).  Each fit integrates at its calibrated fit tolerance.  The truth is Table 7.2 for
500 and 1000 kg; Table 7.2 has no 0 kg column, so for 0 kg the stiffnesses are
extrapolated linearly in load from 1000 and 500 kg (kappa(0) = 2 kappa(500) -
kappa(1000), at least 0.8 kappa(500)) and c3 keeps its 500 kg value.  kappa4,
c4 are Table 6.1's, c1 = c2 = 1 (Table 7.2).

Writes ``campaign.toml``, ``space.toml`` (a small per-configuration grid
around the truth for ``grid+refine``: kappa x {0.85, 1.18}, c3 x {0.7, 1.43}),
``truth.json`` and ``recordings/*.tsv``.  Run ``python examples/make_demo.py
[FOLDER]``; it is deterministic (fixed seeds).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

HEIGHTS = (7000.0, 9500.0, 11000.0)   #: mm, Table 5.1
LOADS = (0.0, 500.0, 1000.0)          #: kg, Table 5.1
FITTED = ("kappa1", "kappa2", "kappa3", "c3")
#: the campaign's model overrides.  No fit tolerance: each fit calibrates its own to
#: [solver].fit_accuracy (0.02 mm, far below the 0.1 mm noise), from 1e-2 at 11 m / 1000 kg
#: down to 3e-5 at 11 m / 0 kg
SETS = ("solver.rtol=1e-4",)
SYNTH_SETS = ("solver.rtol=1e-8",)    #: the recordings: the whole script, integrated tightly
#: the per-configuration grid, factors of the truth (2^4 candidates, none at the truth).  A wider
#: 3^4 grid (kappa x {0.8, 1.05, 1.3}, c3 x {0.3, 1.1, 4}) was tried: it leads 9.5 m / 500 kg to a
#: corner minimum of its box and doubles the time; 11 m / 0 kg needed no wider grid once the fit
#: integrates accurately
GRID_FACTORS = {"kappa1": (0.85, 1.18), "kappa2": (0.85, 1.18), "kappa3": (0.85, 1.18), "c3": (0.7, 1.43)}


def truth(height: float, load: float) -> dict[str, float]:
    """The generating parameters (file units: N mm/rad, N mm s/rad) of one configuration."""
    from mastsway.model.loader import load_model
    from mastsway.model.parameters import resolve_parameters

    model = load_model(None, list(SETS))
    if load > 0:
        return resolve_parameters(model, "table-7.2", height, load).as_dict()
    p500 = resolve_parameters(model, "table-7.2", height, 500.0).as_dict()
    p1000 = resolve_parameters(model, "table-7.2", height, 1000.0).as_dict()
    out = dict(p500)
    for name in ("kappa1", "kappa2", "kappa3"):
        out[name] = float(f"{max(2 * p500[name] - p1000[name], 0.8 * p500[name]):.3g}")
    return out


def key(height: float, load: float) -> str:
    return f"h{height:g}_m{load:g}"


def space_entry(height: float, load: float, values: dict[str, float]) -> str:
    """One ``[[parameter_spaces]]`` entry: a 2^4 grid around the truth (not on it)."""
    lines = ["[[parameter_spaces]]", f"height = {height!r}", f"load = {load!r}",
             f"fixed = {{ c1 = {values['c1']!r}, c2 = {values['c2']!r}, kappa4 = {values['kappa4']!r}, "
             f"c4 = {values['c4']!r} }}"]
    lines += [f"{n} = [{', '.join(f'{values[n] * f:.4g}' for f in fs)}]" for n, fs in GRID_FACTORS.items()]
    return "\n".join(lines) + "\n"


def campaign_text(configs: list[tuple[float, float]]) -> str:
    head = ('# Demo campaign: synthetic recordings of the Table 5.1 matrix (see README.md, truth.json).\n'
            '[campaign]\nname = "demo: Table 5.1 matrix, synthetic"\n'
            f"sets = {list(SETS)!r}\n".replace("'", '"') + 'base_parameters = "table-6.1"\n\n'
            '[fit]\nmethod = "grid+refine"\nspace = "space.toml"\nmarkers = ["mast_frame"]\nwindow = 6.0\n'
            '# the recordings\' zero (pre-pull equilibrium, 1 s of noisy samples) is uncertain:\n'
            'fit_offset = true\n\n'
            '[maps]\nparameters = ["kappa1", "kappa2", "kappa3", "c3"]\n'
            'forms = ["interpolation", "polynomial", "joint"]\n'
            'degree = 1\n')
    body = "".join(f'\n[[configuration]]\nheight = {h!r}\nload = {m!r}\nmeasurement = "recordings/{key(h, m)}.tsv"\n'
                   'markers = { mast_frame = "Mast frame", middle_guide = "Middle guide", '
                   'inner_guide = "Inner guide" }\n' for h, m in configs)
    return head + body


def make_demo(folder: str | Path) -> Path:
    """Write the demo campaign into ``folder``; returns the campaign file."""
    from mastsway.identification.synthetic import synthesize_recording

    folder = Path(folder)
    (folder / "recordings").mkdir(parents=True, exist_ok=True)
    configs = [(h, m) for h in HEIGHTS for m in LOADS]
    truths, releases = {}, {}
    for seed, (h, m) in enumerate(configs):
        values = truth(h, m)
        rec = synthesize_recording(folder / "recordings" / f"{key(h, m)}.tsv", h, m, values, SYNTH_SETS,
                                   noise=0.1, seed=seed, params="table-6.1")
        truths[key(h, m)] = {"height": h, "load": m, "parameters": values, "seed": seed,
                             "release_time_s": rec.release_time}
    (folder / "space.toml").write_text("# Per-configuration grids around the truth (examples/make_demo.py)\n\n"
                                       + "\n".join(space_entry(h, m, truths[key(h, m)]["parameters"])
                                                   for h, m in configs), encoding="utf-8")
    (folder / "truth.json").write_text(json.dumps(truths, indent=2) + "\n", encoding="utf-8")
    (folder / "campaign.toml").write_text(campaign_text(configs), encoding="utf-8")
    return folder / "campaign.toml"


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent / "demo_campaign"
    print(f"demo campaign -> {make_demo(target)}")
