"""What the tests of hostile input share: the CLI in this process and the one-line error check."""
from click.testing import CliRunner

from mastsway.cli import main


def invoke(args):
    """Run ``mastsway ARGS`` in this process (click's runner)."""
    return CliRunner().invoke(main, [str(a) for a in args])


def one_line_error(result, *words):
    """Exit 2, one stderr line starting 'mastsway: error:' that holds every one of ``words``."""
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert len(lines) == 1 and lines[0].startswith("mastsway: error:"), result.stderr
    assert "Traceback" not in result.output
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]
