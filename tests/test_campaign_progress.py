"""A campaign's rounds of tasks draw a progress bar with the time left (tqdm, on stderr)."""
from mastsway.campaign.distributed import TaskRunner


def _square(x):
    return x * x


def test_a_round_draws_a_bar_counting_every_task(capsys):
    seen = []
    with TaskRunner("serial", progress=True) as runner:
        out = runner.run(_square, {"a": (2,), "b": (3,), "c": (4,)}, on_result=lambda k, v: seen.append(k),
                         desc="configuration fits")
    err = capsys.readouterr().err
    assert out == {"a": 4, "b": 9, "c": 16} and seen == ["a", "b", "c"]
    assert "configuration fits: 100%" in err and "3/3" in err and "<00:00" in err   # elapsed<time left
    with TaskRunner("serial") as runner:                                            # no bar unless asked
        runner.run(_square, {"a": (2,)})
    assert capsys.readouterr().err == ""
