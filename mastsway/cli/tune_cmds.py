"""``mastsway tune``: tune a mast by eye in the browser, then let the fit finish the job.

Starts the local web app of :mod:`mastsway.tuner` on 127.0.0.1 only (a free
port unless ``--port``), prints its URL with this session's token
(``http://127.0.0.1:PORT/?token=...``) and serves until Ctrl-C; it opens no
browser.  The mast, the space and the criterion are checked first (one line
``mastsway: error: ...``, exit code 2, as every command); a recording that does
not load is reported on the terminal and on the page, where another one (or a
corrected marker map) can be loaded.
"""
from __future__ import annotations

from pathlib import Path

import click

from mastsway.cli.fit_cmds import _out_dir, fit_setup, problem_options
from mastsway.cli.options import with_mast_options


@click.command()
@click.argument("recording", type=click.Path(dir_okay=False))
@with_mast_options
@problem_options
@click.option("--out", default=None, type=click.Path(file_okay=False),
              help="Folder for saved parameter sets and the refine's evaluations.sqlite "
                   "(default: tune-<recording name>).")
@click.option("--port", type=click.IntRange(0, 65535), default=0, show_default=True,
              help="Port on 127.0.0.1 (0: a free one).")
def tune(recording, height, load, model_file, sets, params, marker_map, axis, release_time,
         sway_csv, space, markers, window, max_shift, fit_offset, out, port):
    """Tune stiffness and damping by eye against a recording (thesis section 7.1, steps 1-3)."""
    from mastsway.errors import require_extra

    require_extra("starlette", "tuner")
    require_extra("uvicorn", "tuner")
    from mastsway.tuner.app import create_app
    from mastsway.tuner.server import bind, new_token, port_of, serve, url_of
    from mastsway.tuner.session import RecordingRequest, TuneSession

    def log(message: str) -> None:
        click.echo(message, err=True)

    setup = fit_setup(height, load, model_file, sets, params, space, markers, window, max_shift,
                      fit_offset, sway_csv)
    outdir = _out_dir(out or f"tune-{Path(recording).stem}")
    sock = bind(port)
    token = new_token()
    log(f"calibrating the integrator for {height:g} mm, {load:g} kg ...")
    session = TuneSession(setup, outdir, log)
    error = session.load(RecordingRequest(str(recording), marker_map, axis, release_time, sway_csv))
    if error:
        log(f"mastsway: error: {error}")
        log("the page shows it; load another recording there")
    click.echo(f"mastsway tune: serving {url_of(sock, token)} (Ctrl-C stops)", nl=True)
    try:
        serve(create_app(session, token, port_of(sock)), sock)
    except KeyboardInterrupt:     # Ctrl-C: uvicorn has shut down, passes the signal on
        pass
    finally:
        session.close()
    log("mastsway tune: stopped")


COMMANDS = [tune]
