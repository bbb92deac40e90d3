"""One self-contained HTML report of a campaign (PNG plots embedded as base64, no network).

Sections: the Table 7.2-like campaign table (parameters, J, 95 % intervals),
per-configuration fit plots (measured against simulated, every marker), the
parameter maps as surfaces over (h, m) (like Figure 7.1) with their
leave-one-configuration-out errors, and f, zeta, A against height and load
(eqs. 8.1-8.4: zeta = zeta(m), f = f(m), f = f(h), A = A(h)), measured beside
simulated.  A tiny inline script records in the page whether every image
decoded (``#render-check``), which the headless-browser test reads.
"""
from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mastsway.campaign.maps import LooSummary, ParameterMap  # noqa: E402
from mastsway.campaign.rows import FLAG_LEGEND, FLAG_MARKS, CampaignRow, read_fit, row_from_json  # noqa: E402,F401
from mastsway.plotting import save_figure, tight_layout  # noqa: E402


@dataclass(frozen=True)
class Characteristics:
    """f (Hz), zeta (-), A (mm, deflection before release) of one marker, measured and simulated."""

    key: str
    height: float
    load: float
    marker: str
    measured: tuple[float, float, float]
    simulated: tuple[float, float, float]


@dataclass(frozen=True)
class FitTraces:
    """Measured and simulated sway of one configuration: time (s) and marker -> mm."""

    key: str
    title: str
    time_measured: np.ndarray
    measured: dict[str, np.ndarray]
    time_simulated: np.ndarray
    simulated: dict[str, np.ndarray]


@dataclass
class ReportData:
    """Everything the report shows; ``statements``: lines such as the LOO sway errors."""

    title: str
    rows: Sequence[CampaignRow]
    traces: Sequence[FitTraces] = ()
    maps: dict[str, ParameterMap] = field(default_factory=dict)
    loo: dict[str, LooSummary] = field(default_factory=dict)
    characteristics: Sequence[Characteristics] = ()
    statements: Sequence[str] = ()
    #: form -> {(height mm, load kg): leave-one-out RMS sway error mm, or why it did not simulate}
    loo_sway: dict[str, dict[tuple[float, float], float | str]] = field(default_factory=dict)
    joint: str = ""   #: what the joint map's fit achieved (:func:`joint_statement`)


FIGURE_DPI = 120   #: the report's figures: a 7 in wide fit figure is 840 px


def png_base64(fig) -> str:
    """The figure as a base64 PNG string; closes the figure."""
    buf = io.BytesIO()
    save_figure(fig, buf, format="png", dpi=FIGURE_DPI, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def fit_figure(tr: FitTraces):
    """Measured (dots) against simulated (lines) sway, one panel per marker."""
    markers = list(tr.simulated)
    fig, axes = plt.subplots(len(markers), 1, figsize=(7.5, 2.2 * len(markers)), sharex=True, squeeze=False)
    for ax, m in zip(axes[:, 0], markers):
        if m in tr.measured:
            ax.plot(tr.time_measured, tr.measured[m], ".", ms=2, color=MEASURED_COLOUR, label="measured")
        ax.plot(tr.time_simulated, tr.simulated[m], "-", lw=1.2, color=SIMULATED_COLOUR, label="simulated")
        ax.set_ylabel(f"{m}\n[mm]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title(tr.title, fontsize=9)
    axes[-1, 0].set_xlabel("time since release [s]")
    return fig


def surface_figure(pmap: ParameterMap, name: str, n: int = 25,
                   flagged: dict[tuple[float, float], list[str]] | None = None):
    """log10 of one mapped parameter over (h m, m kg) with the fitted points (like Figure 7.1);
    ``flagged``: (height mm, load kg) -> flags of this parameter there ("at bound",
    "undetermined"), drawn as hollow black markers and named in the legend."""
    h = np.array([p.height for p in pmap.points])
    m = np.array([p.load for p in pmap.points])
    hh, mm = np.meshgrid(np.linspace(h.min(), h.max(), n), np.linspace(m.min(), m.max(), n))
    z = pmap.log_predict(hh.ravel(), mm.ravel())[name].reshape(hh.shape)
    fig = plt.figure(figsize=(5.6, 4.4))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(hh / 1000, mm, z, cmap="viridis", alpha=0.8, linewidth=0)
    z_pts = np.log10([p.values[name] for p in pmap.points])
    bad = np.array([bool((flagged or {}).get((p.height, p.load))) for p in pmap.points], bool)
    ax.scatter(h[~bad] / 1000, m[~bad], z_pts[~bad], color="red", s=18, depthshade=False, label="fitted")
    if bad.any():
        ax.scatter(h[bad] / 1000, m[bad], z_pts[bad], facecolor="none", edgecolor="black", marker="D", s=30,
                   depthshade=False, label="fitted: at bound / undetermined")
    ax.legend(fontsize=6, loc="upper left")
    ax.set_xlabel("h [m]")
    ax.set_ylabel("m [kg]")
    ax.set_zlabel(f"log10 {name}")
    ax.set_title(f"{name}: {pmap.label} map", fontsize=9)
    return fig


MEASURED_COLOUR, SIMULATED_COLOUR = "black", "tab:red"   #: in every plot of the report
LEVEL_MARKERS = ("o", "s", "^", "v", "D", "P")


def characteristics_figure(chars: Sequence[Characteristics], marker: str):
    """f, zeta, A of one marker against height (eqs. 8.3, 8.4) and load (eqs. 8.1, 8.2)."""
    rows = [c for c in chars if c.marker == marker]
    fig, axes = plt.subplots(2, 3, figsize=(10, 5.2))
    labels = ("f [Hz]", "zeta [-]", "A [mm]")
    for r, (axis, groupby) in enumerate((("height", "load"), ("load", "height"))):
        for k, lab in enumerate(labels):
            ax = axes[r, k]
            for j, level in enumerate(sorted({getattr(c, groupby) for c in rows})):
                sel = sorted((c for c in rows if getattr(c, groupby) == level), key=lambda c: getattr(c, axis))
                x = [getattr(c, axis) / (1000 if axis == "height" else 1) for c in sel]
                # measured black, simulated red (issue 9: one colour for both hid which is which);
                # the level of the other variable is told by the marker shape
                shape = LEVEL_MARKERS[j % len(LEVEL_MARKERS)]
                ax.plot(x, [c.measured[k] for c in sel], shape, color=MEASURED_COLOUR, ls="none",
                        label=f"{groupby} {level:g} measured")
                ax.plot(x, [c.simulated[k] for c in sel], shape, color=SIMULATED_COLOUR, ls="--", mfc="none",
                        label=f"{groupby} {level:g} simulated")
            ax.set_xlabel("h [m]" if axis == "height" else "m [kg]")
            ax.set_ylabel(lab)
            ax.grid(alpha=0.3)
        axes[r, 0].legend(fontsize=6)
    fig.suptitle(f"{marker}: f, zeta, A against height and load (eqs. 8.1-8.4); measured black, "
                 f"simulated red (hollow, dashed)", fontsize=9)
    tight_layout(fig)
    return fig


def _fmt(x: float) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{x:.3g}"


def _e(text) -> str:
    """Text from a results file, escaped for HTML (element content and quoted attributes)."""
    return html.escape(str(text), quote=True)


def table_html(rows: Sequence[CampaignRow]) -> str:
    """The campaign table: value [95 % interval] per parameter, J and RMS per configuration;
    values on a bound of the space or undetermined are marked (:data:`FLAG_MARKS`), greyed
    and explained."""
    names = sorted({n for r in rows for n in r.parameters}, key=lambda n: (n[0] != "k", n))
    head = "".join(f"<th>{_e(n)}</th>" for n in names)
    body = []
    for r in rows:
        cells = []
        for n in names:
            lo, hi = r.intervals.get(n, (float("nan"), float("nan")))
            ci = f"<br><small>[{_fmt(lo)}, {_fmt(hi)}]</small>" if n in r.intervals else ""
            flags = r.flags(n)
            attr = f' class="flagged" title="{_e(", ".join(flags))}"' if flags else ""
            cells.append(f"<td{attr}>{_fmt(r.parameters.get(n, float('nan')))}{_e(r.mark(n))}{ci}</td>")
        body.append(f"<tr><td>{r.height / 1000:g}</td><td>{r.load:g}</td>{''.join(cells)}"
                    f"<td>{_fmt(r.criterion)}</td><td>{_fmt(r.rms)}</td></tr>")
    legend = (f'<p class="legend">{_e(FLAG_LEGEND)}</p>'
              if any(r.at_bound or r.undetermined for r in rows) else "")
    return (f"<table><tr><th>h [m]</th><th>m [kg]</th>{head}<th>J [mm²]</th><th>RMS [mm]</th></tr>"
            + "".join(body) + "</table>" + legend)


def loo_html(loo: dict[str, LooSummary]) -> str:
    """RMS log10 leave-one-configuration-out error per map form and parameter."""
    if not loo:
        return ""
    names = sorted({n for s in loo.values() for n in s.rms_log_error()})
    rows = "".join(f"<tr><td>{_e(form)}</td>" + "".join(f"<td>{_fmt(s.rms_log_error().get(n, float('nan')))}</td>"
                                                       for n in names) + "</tr>" for form, s in loo.items())
    skipped = "".join(f"<li>{_e(form)}: {_e(x)}</li>" for form, s in loo.items() for x in s.skipped)
    return ("<p>Leave-one-configuration-out RMS error of log10(parameter) (0.1 = a factor 1.26):</p>"
            f"<table><tr><th>map</th>{''.join(f'<th>{_e(n)}</th>' for n in names)}</tr>{rows}</table>"
            + (f"<ul>{skipped}</ul>" if skipped else ""))


def loo_sway_html(loo_sway: dict[str, dict[tuple[float, float], float | str]]) -> str:
    """Which map to trust: per left-out configuration and map, the RMS sway error (mm) of that
    configuration simulated with the map built without it; the mean per map in the last row."""
    if not loo_sway:
        return ""
    forms = list(loo_sway)
    configs = sorted({hm for errs in loo_sway.values() for hm in errs})

    def cell(e) -> str:
        return f'<td title="{_e(e)}">failed</td>' if isinstance(e, str) else f"<td>{_fmt(e)}</td>"

    body = "".join(f"<tr><td>{h / 1000:g}</td><td>{m:g}</td>"
                   + "".join(cell(loo_sway[f].get((h, m), float("nan"))) for f in forms) + "</tr>"
                   for h, m in configs)
    means = [np.mean([e for e in loo_sway[f].values() if not isinstance(e, str)] or [np.nan]) for f in forms]
    best = forms[int(np.nanargmin(means))] if np.any(np.isfinite(means)) else None
    foot = ('<tr><th colspan="2">mean</th>' + "".join(f"<th>{_fmt(x)}</th>" for x in means) + "</tr>")
    return ("<h2>Which map to trust: leave-one-configuration-out sway error</h2>"
            "<p>RMS sway error [mm] of each configuration simulated with the map built without it"
            + (f"; lowest on average: <b>{_e(best)}</b>" if best else "") + ".</p>"
            f"<table><tr><th>h [m]</th><th>m [kg]</th>{''.join(f'<th>{_e(f)}</th>' for f in forms)}</tr>"
            f"{body}{foot}</table>")


def _img(b64: str, alt: str) -> str:
    return f'<figure><img class="plot" alt="{_e(alt)}" src="data:image/png;base64,{b64}"></figure>'


CHECK_SCRIPT = """<script>
window.addEventListener('error', function (e) { document.body.setAttribute('data-errors', 'yes'); });
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img.plot'), ok = 0;
  imgs.forEach(function (i) { if (i.complete && i.naturalWidth > 0) ok++; });
  document.getElementById('render-check').textContent = 'images ' + ok + '/' + imgs.length + ' rendered';
});
</script>"""

STYLE = """<style>body{font-family:sans-serif;margin:2em;max-width:75em}table{border-collapse:collapse;margin:1em 0}
td,th{border:1px solid #bbb;padding:.25em .6em;text-align:right}figure{display:inline-block;margin:.3em;max-width:100%}img.plot{max-width:100%;height:auto}
#render-check{color:#888;font-size:small}.flagged{color:#888;font-style:italic}
.legend{font-size:small;color:#555}</style>"""


def render_html(data: ReportData) -> str:
    """The whole report as one HTML string."""
    parts = [f"<h1>{_e(data.title)}</h1>", "<h2>Campaign table (cf. Table 7.2)</h2>", table_html(data.rows)]
    parts.append(loo_sway_html(data.loo_sway))
    if data.joint:
        parts.append(f'<p class="statement">{_e(data.joint)}</p>')
    if data.statements:
        parts.append("<details><summary>Each leave-one-out sway error, in words</summary><ul>"
                     + "".join(f'<li class="statement">{_e(s)}</li>' for s in data.statements)
                     + "</ul></details>")
    if data.traces:
        parts.append("<h2>Fits: measured against simulated</h2>")
        parts += [_img(png_base64(fit_figure(t)), f"fit {t.key}") for t in data.traces]
    if data.maps:
        parts.append("<h2>Parameter maps (cf. Figure 7.1)</h2>" + loo_html(data.loo))
        for form, pmap in data.maps.items():
            parts.append(f"<h3>{_e(form)}</h3>")
            parts += [_img(png_base64(surface_figure(pmap, n, flagged={(r.height, r.load): r.flags(n) for r in data.rows})),
                           f"map {form} {n}") for n in pmap.names]
    if data.characteristics:
        parts.append("<h2>f, ζ, A against height and load (eqs. 8.1–8.4)</h2>")
        for marker in dict.fromkeys(c.marker for c in data.characteristics):
            parts.append(_img(png_base64(characteristics_figure(data.characteristics, marker)),
                              f"characteristics {marker}"))
    n_images = sum(p.count('<img class="plot"') for p in parts)
    # filled here; the inline script then replaces it by how many images the browser decoded
    check = f"{n_images} images embedded; rendering checked by the browser's script when it runs"
    return ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(data.title)}</title>{STYLE}</head><body>" + "\n".join(parts)
            + f'<p id="render-check">{check}</p>' + CHECK_SCRIPT + "</body></html>\n")


def write_report(data: ReportData, path: str | Path) -> Path:
    """Write the report (atomically: :mod:`mastsway.files.outputs`); returns its path."""
    from mastsway.files.outputs import write_text

    return write_text(path, render_html(data), "--out")


def loo_statements(loo_files: dict[str, dict]) -> list[str]:
    """One line per map form and left-out configuration: the RMS sway error (mm) of that
    configuration simulated with the map built without it, e.g.
    ``"interpolation map without h = 9.5 m, m = 500 kg: RMS sway error 0.512 mm (mast_frame, 0-6 s)"``."""
    lines = []
    for form, d in loo_files.items():
        where = f"{', '.join(d.get('sway_markers', []))}, 0-{d.get('sway_window_s', float('nan')):g} s"
        errs = [p["sway_rms_mm"] for p in d["predictions"] if p.get("sway_rms_mm") is not None]
        for p in d["predictions"]:
            without = f"{form} map without h = {p['height'] / 1000:g} m, m = {p['load']:g} kg"
            if p.get("sway_rms_mm") is not None:
                lines.append(f"{without}: RMS sway error {p['sway_rms_mm']:.3f} mm ({where})")
            elif p.get("sway_failure"):
                lines.append(f"{without}: {p['sway_failure']}")
        failed = sum(1 for p in d["predictions"] if p.get("sway_failure"))
        if errs:
            lines.append(f"{form} map: mean leave-one-out RMS sway error {np.mean(errs):.3f} mm "
                         f"over {len(errs)} configurations"
                         + (f" ({failed} more did not simulate)" if failed else ""))
    return lines


def joint_statement(fit: dict) -> str:
    """What the joint map achieved (``maps/joint.fit.json``): J summed over the configurations
    against the polynomial through the fitted points and the per-configuration fits (mm^2)."""
    n = len(fit["per_configuration"])
    return (f"joint map: J summed over the {n} configurations {fit['criterion_mm2']:.4g} mm² "
            f"(polynomial through the fitted points: {fit['start_criterion_mm2']:.4g} mm²; "
            f"the {n} per-configuration fits: {fit['point_fits_criterion_mm2']:.4g} mm²)")


def report_data(folder: Path) -> ReportData:
    """Everything a campaign results folder (``mastsway campaign run --out``) holds, for the report."""

    from mastsway.campaign.maps import LooPrediction, LooSummary, load_map
    from mastsway.errors import MastswayInputError


    if not folder.is_dir():
        raise MastswayInputError(f"report {folder}: no such folder (a `mastsway campaign run --out` folder)")
    fits = [read_fit(f) for f in sorted((folder / "fits").glob("*.json"))]
    if not fits:
        raise MastswayInputError(f"report {folder}: no fits/*.json (run `mastsway campaign run` first)")
    fits.sort(key=lambda d: (d["height"], d["load"]))
    rows = [row_from_json(d) for d in fits]
    traces, chars = [], []
    for d in fits:
        tr = d.get("traces")
        if tr:
            meas, sim = tr["measured"], tr["simulated"]
            row = row_from_json(d)
            flagged = "; ".join(f"{n} {' and '.join(row.flags(n))}" for n in row.parameters if row.flags(n))
            traces.append(FitTraces(d["key"], f"h = {d['height'] / 1000:g} m, m = {d['load']:g} kg: "
                                    f"J = {d['criterion']:.4g} mm², RMS = {d['rms']:.3g} mm"
                                    + (f"\n(not estimates: {flagged})" if flagged else ""),
                                    np.asarray(meas["time"]), {m: np.asarray(v) for m, v in meas.items() if m != "time"},
                                    np.asarray(sim["time"]), {m: np.asarray(v) for m, v in sim.items() if m != "time"}))
        ch = d.get("characteristics")
        if ch:
            chars += [Characteristics(d["key"], d["height"], d["load"], m, tuple(ch["measured"][m]),
                                      tuple(ch["simulated"][m])) for m in ch["simulated"] if m in ch["measured"]]
    maps, loo, loo_files = {}, {}, {}
    for f in sorted((folder / "maps").glob("*.json")):
        if f.name.endswith((".loo.json", ".fit.json")):
            continue
        maps[f.stem] = load_map(f)
        loo_file = f.with_suffix(".loo.json")
        if loo_file.is_file():
            j = _results_json(loo_file, ("predictions", "skipped"))
            try:
                loo[f.stem] = LooSummary(f.stem, tuple(LooPrediction(float(p["height"]), float(p["load"]),
                                                                     dict(p["predicted"]), dict(p["actual"]))
                                                       for p in j["predictions"]), tuple(map(str, j["skipped"])))
            except (KeyError, TypeError, ValueError):
                raise MastswayInputError(f"{loo_file}: not a leave-one-out file of mastsway campaign run "
                                         f"(damaged? rerun the campaign)") from None
            loo_files[f.stem] = j
    joint_fit = folder / "maps" / "joint.fit.json"
    try:
        joint = joint_statement(_results_json(joint_fit, ("per_configuration",))) if joint_fit.is_file() else ""
    except (KeyError, TypeError, ValueError):
        raise MastswayInputError(f"{joint_fit}: not a joint-map summary of mastsway campaign run "
                                 f"(damaged? rerun the campaign)") from None
    loo_sway = {form: {(p["height"], p["load"]): p.get("sway_failure") or p["sway_rms_mm"]
                       for p in d["predictions"] if p.get("sway_failure") or p.get("sway_rms_mm") is not None}
                for form, d in loo_files.items()}
    loo_sway = {form: errs for form, errs in loo_sway.items() if errs}
    return ReportData(campaign_title(folder), rows, traces, maps, loo, chars, loo_statements(loo_files),
                      loo_sway, joint)


def campaign_title(folder: Path) -> str:
    """The report's title: the campaign's ``[campaign] name`` (stored by ``campaign run`` in
    ``campaign.json``), else the results folder's name."""
    info = folder / "campaign.json"
    name = _results_json(info, ("name",)).get("name") if info.is_file() else None
    return f"{name}: campaign report" if isinstance(name, str) and name.strip() else \
        f"mastsway campaign {folder.name}"


def _results_json(path: Path, keys: Sequence[str]) -> dict:
    """A JSON object from a results folder that must hold ``keys``; one line naming the file if it
    cannot be read (its contents are not echoed)."""
    import json

    from mastsway.errors import MastswayInputError
    from mastsway.files.inputs import read_text

    try:
        data = json.loads(read_text(path, what="results file"))
    except (MastswayInputError, json.JSONDecodeError, RecursionError) as exc:
        raise MastswayInputError(f"{path}: cannot be read as JSON ({type(exc).__name__}; damaged or cut off? "
                                 f"rerun `mastsway campaign run`)") from None
    if not isinstance(data, dict) or any(k not in data for k in keys):
        raise MastswayInputError(f"{path}: not a file of mastsway campaign run (expected the keys "
                                 f"{', '.join(keys)})")
    return data
