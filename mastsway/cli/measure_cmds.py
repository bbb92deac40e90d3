"""``mastsway inspect``, ``characterize`` and ``synth``: sway measurements (thesis chapter 5)."""
from __future__ import annotations

import json

import click

from mastsway.cli.options import with_mast_options


def _pm(value: float, std: float) -> str:
    """'  1.2345 ±0.0012' in a 20-character column; '-' for what is unknown."""
    import math

    v = f"{value:.4f}" if math.isfinite(value) else "-"
    s = f"±{std:<7.4f}" if math.isfinite(std) else " " * 8
    return f"{v:>12} {s}"


def _json_dump(data) -> None:
    click.echo(json.dumps(data, indent=2, allow_nan=False))


@click.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a summary.")
def inspect(file: str, as_json: bool) -> None:
    """Show what a recording holds: markers, frames, rate, duration, gaps.

    FILE: a QTM TSV (3D or 6DOF) or C3D export, or a CSV (time + one column per marker).
    """
    from mastsway.measurements.io import read_recording

    rec = read_recording(file)
    gaps = {}
    for name in rec.markers:
        runs = rec.gaps(name)
        longest = max((g.length for g in runs), default=0)
        gaps[name] = {"missing": int(sum(g.length for g in runs)), "gaps": len(runs),
                      "longest": int(longest), "longest_s": longest / rec.rate}
    info = {
        "file": file, "format": rec.meta.get("format"), "kind": rec.kind,
        "frames": rec.n_frames, "frequency": rec.rate, "duration": rec.duration,
        "first_frame": int(rec.frames[0]) if rec.frames is not None else 1,
        "start_time": float(rec.time[0]), "markers": list(rec.markers),
        "gaps": gaps, "events": [{"name": e.name, "time": e.time, "frame": e.frame}
                                 for e in rec.events],
    }
    if rec.kind == "6dof":
        info["bodies"] = list(rec.bodies)
    if as_json:
        _json_dump(info)
        return
    label = "bodies" if rec.kind == "6dof" else "markers"
    click.echo(f"{file}: {info['format']} ({rec.kind}), {rec.n_frames} frames at "
               f"{rec.rate:g} Hz, {rec.duration:.3f} s from t = {rec.time[0]:g} s "
               f"(frame {info['first_frame']})")
    click.echo(f"{len(rec.markers)} {label}:")
    width = max(len(n) for n in rec.markers)
    for name in rec.markers:
        g = gaps[name]
        text = "no gaps" if not g["gaps"] else (
            f"{g['missing']} missing samples in {g['gaps']} gaps, longest {g['longest']} "
            f"frames ({g['longest_s']:.3f} s)")
        click.echo(f"  {name:<{width}}  {text}")
    for e in rec.events:
        click.echo(f"event {e.name!r} at t = {e.time:g} s" +
                   (f" (frame {e.frame})" if e.frame is not None else ""))


@click.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--marker-map", default=None, metavar="MODEL=NAME,...",
              help="Which recorded marker is which model marker, e.g. "
                   "mast_frame=M1,middle_guide=M2,inner_guide=M3.")
@click.option("--axis", default="x", show_default=True,
              help="Sway axis: x, y, z (or -x ...), an angle in degrees (capture +X rotated "
                   "about +Z towards +Y), or auto (principal direction of motion).")
@click.option("--release-time", type=float, default=None,
              help="Release time, s from the file's start (default: detected).")
@click.option("--window", type=float, default=6.0, show_default=True,
              help="Seconds after release to characterise (0: all).")
@click.option("--max-gap", type=float, default=0.1, show_default=True,
              help="Longest gap (s) filled by interpolation.")
@click.option("--reference", type=click.Choice(["pre-pull", "end", "none"]),
              default="pre-pull", show_default=True,
              help="Equilibrium: before the pull (procedure step 4), at the end, or the "
                   "capture frame's origin.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@click.option("--plot", type=click.Path(dir_okay=False), default=None,
              help="Save a PNG of the trace with its fitted envelope.")
def characterize(file: str, marker_map: str | None, axis: str, release_time: float | None,
                 window: float, max_gap: float, reference: str, as_json: bool,
                 plot: str | None) -> None:
    """Sway characteristics (thesis 8.2) per model marker: frequency, damping, deflection.

    FILE: a recording (QTM TSV/C3D/CSV, the pull and release are found in it) or a
    simulation CSV from `mastsway simulate` (time since release, deflection mm).
    """
    from mastsway.errors import MastswayInputError
    from mastsway.measurements.characteristics import SETTLING_FRACTION, characterize as characterize_trace
    from mastsway.measurements.io import read_recording
    from mastsway.measurements.preprocess import (extract_sway, is_sway_trace,
                                                  parse_marker_map, trace_from_recording)

    if not 0 <= window < float("inf"):
        raise MastswayInputError(f"--window {window:g}: must be a number of seconds >= 0 (0: all)")
    if not 0 <= max_gap < float("inf"):
        raise MastswayInputError(f"--max-gap {max_gap:g}: must be a number of seconds >= 0")
    from mastsway.cli.sim_cmds import check_writable

    check_writable(plot, "--plot")
    rec = read_recording(file)
    extraction = None
    if is_sway_trace(rec):
        trace = trace_from_recording(rec, window or None)
    else:
        extraction = extract_sway(rec, parse_marker_map(marker_map), axis, release_time,
                                  window or None, max_gap=max_gap, reference=reference)
        trace = extraction.trace
    results = characterize_trace(trace)
    rel = trace.meta.get("release_time", 0.0)
    summary = {
        "file": file, "release_time": rel, "release_frame": trace.meta.get("release_frame"),
        "release_detected": trace.meta.get("release_detected", False),
        "window": float(trace.time[-1]), "rate": trace.rate,
        "axis": trace.meta.get("axis"), "marker_map": trace.meta.get("marker_map"),
        "markers": {m: {"frequency": r.frequency, "damping_ratio": r.damping_ratio,
                        "deflection": r.deflection, "release_time": rel, **r.to_dict()}
                    for m, r in results.items()},
    }
    if plot:
        from mastsway.measurements.plots import plot_characteristics
        from mastsway.files.outputs import StagedOutputs

        with StagedOutputs() as staged:
            plot_characteristics(trace, results, staged.path(plot, "--plot"), extraction, title=file)
    if as_json:
        from mastsway.files.jsonsafe import json_safe

        _json_dump(json_safe(summary))
        return
    click.echo(f"{file}: release at {rel:.3f} s"
               + (f" (frame {summary['release_frame']})" if summary["release_frame"] else "")
               + f", {summary['window']:.2f} s characterised at {trace.rate:.4g} Hz")
    click.echo(f"{'marker':<14}{'f [Hz]':>12}{'':9}{'zeta (fit)':>12}{'':9}"
               f"{'zeta (log dec)':>12}{'':9}{'deflection':>12}{'settling':>10}  into the band")
    for m, r in results.items():
        if not r.oscillates:
            click.echo(f"{m:<14}{'overdamped / no oscillation':^63}{r.deflection:>9.2f} mm")
            continue
        click.echo(f"{m:<14}{_pm(r.frequency, r.frequency_std)}"
                   f"{_pm(r.damping_ratio, r.damping_ratio_std)}"
                   f"{_pm(r.damping_ratio_logdec, r.damping_ratio_logdec_std)}"
                   f"{r.deflection:>9.2f} mm{r.settling_time:>8.2f} s  ±{r.settling_band:.3g} mm"
                   + (" (extrapolated)" if r.settling_method == "extrapolated" else ""))
    click.echo(f"settling: s after release until the sway stays within ±band about its rest: "
               f"{SETTLING_FRACTION:.0%} of the deflection before release, at least 3 noise SD")
    if plot:
        click.echo(f"plot: {plot}")


@click.command()
@with_mast_options
@click.option("--out", type=click.Path(dir_okay=False), required=True,
              help="The QTM TSV file to write.")
@click.option("--noise", type=float, default=0.1, show_default=True,
              help="Marker noise, mm (standard deviation per coordinate).")
@click.option("--idle", type=float, default=2.0, show_default=True,
              help="Seconds at equilibrium recorded before the pull.")
@click.option("--gaps", "n_gaps", type=int, default=3, show_default=True,
              help="Number of short gaps (2-5 frames) written as empty cells.")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
@click.option("--truth", type=click.Path(dir_okay=False), default=None,
              help="Also write the simulated sway trace (CSV, s since release, mm).")
def synth(height: float, load: float, model_file: str | None, sets: tuple[str, ...],
          params: str | None, out: str, noise: float, idle: float, n_gaps: int, seed: int,
          truth: str | None) -> None:
    """Simulate a sway test and write it as a QTM 3D TSV recording.

    Three markers in a capture frame with an offset and a small rotation, noise,
    idle time before the pull, the pull, the release and a few gaps.
    """
    import math

    from mastsway.runtime.budget import check_memory
    from mastsway.cli.case_options import case_from_options
    from mastsway.cli.sim_cmds import check_writable
    from mastsway.errors import MastswayInputError
    from mastsway.measurements.synth import write_synthetic_recording
    from mastsway.files.outputs import StagedOutputs
    from mastsway.simulation import run_sway_test
    from mastsway.simulation.script import parse_script

    if not 0 <= noise < math.inf:
        raise MastswayInputError(f"--noise {noise:g}: must be a number of mm >= 0")
    if not 1.5 <= idle < math.inf:
        raise MastswayInputError(f"--idle {idle:g}: must be a number of seconds >= 1.5")
    if n_gaps < 0:
        raise MastswayInputError(f"--gaps {n_gaps}: must be >= 0")
    for path, opt in ((out, "--out"), (truth, "--truth")):
        check_writable(path, opt)
    case = case_from_options(height, load, model_file, sets, params)
    model = case.model()
    dynamic = [s for s in parse_script(model.data["script"]["steps"], model.source, model) if s.kind == "dynamic"]
    if dynamic:   # frames of idle time at the finest output rate; per frame 3 markers x 3 coordinates,
        #           as float arrays while built and ~10 characters of text each
        frames = idle / min(s.dtout for s in dynamic) + sum(s.duration / s.dtout for s in dynamic)
        check_memory(frames * 9 * 100, f"--idle {idle:g} s")
    result = run_sway_test(height, load, model_file=model_file, overrides=sets, params=params)
    if result.release_time is None or result.pre_pull_time is None:
        raise MastswayInputError("the simulation has no pull and release to record")
    with StagedOutputs() as staged:
        info = write_synthetic_recording(result, staged.path(out, "--out"), idle=idle, noise=noise,
                                         n_gaps=n_gaps, seed=seed,
                                         description=f"mastsway synthetic sway test H={height:g} mm "
                                                     f"M={load:g} kg")
        if truth:
            info.truth.to_csv(staged.path(truth, "--truth"))
    click.echo(f"{out}: {info.n_frames} frames at {info.rate:g} Hz, pull at "
               f"{info.pull_time:.3f} s, release at {info.release_time:.3f} s "
               f"(frame {info.release_frame}), noise {noise:g} mm, {len(info.gaps)} gaps")


COMMANDS = [inspect, characterize, synth]
