"""Kept runs: each finished run of a reproduction is stored in ``--out``/runs, read back by the same
command run again, and kept when the runs are interrupted. The runs are stand-ins (``run_ring``
patched), as in test_reproduce."""

import pytest

from signalsight.experiments.interrupted import Interrupted
from signalsight.experiments.paper import reproduce as rp
from signalsight.sim.runner import RunConfig
from signalsight.sim.scenario import RingScenario

from .test_reproduce import fake_result


@pytest.fixture
def ran(monkeypatch):
    """``run_ring`` patched; the list holds each run's (left, right); a run of 30/30 with
    ``stop`` set raises KeyboardInterrupt, as Ctrl-C or SIGTERM do."""
    log = []

    def run_ring(scenario, network, config, **kwargs):
        if log and log[0] == "stop" and scenario.left == 30:
            raise KeyboardInterrupt
        log.append((scenario.left, scenario.right))
        return fake_result(scenario, config)

    monkeypatch.setattr(rp, "run_ring", run_ring)
    return log


def jobs():
    return [
        rp.Job(RingScenario(22, 24), RunConfig(duration_s=60.0)),
        rp.Job(RingScenario(30, 30), RunConfig(duration_s=60.0)),
        rp.Job(RingScenario(35, 37), RunConfig(duration_s=60.0, sensor="vision")),
    ]


def test_a_second_call_reads_every_run_back(ran, tmp_path):
    cache = rp.RunCache(tmp_path / "runs")
    first = rp.run_jobs(jobs(), network=None, workers=1, cache=cache)
    assert len(ran) == 3 and len(cache) == 3
    second = rp.run_jobs(jobs(), network=None, workers=1, cache=cache)
    assert len(ran) == 3  # nothing ran again
    assert {k: r.metrics for k, r in second.items()} == {k: r.metrics for k, r in first.items()}


def test_the_costliest_run_goes_first(ran):
    rp.run_jobs(jobs(), network=None, workers=1)
    assert ran[0] == (35, 37)  # the vision run


def test_an_interrupt_keeps_the_finished_runs_and_a_rerun_resumes(ran, tmp_path):
    cache = rp.RunCache(tmp_path / "runs")
    ran.append("stop")
    with pytest.raises(Interrupted) as info:
        rp.run_jobs(jobs(), network=None, workers=1, cache=cache)
    assert info.value.done == 2 and info.value.total == 3
    assert "2 of 3 runs" in str(info.value) and str(tmp_path / "runs") in str(info.value)
    assert Interrupted.last is info.value
    assert len(cache) == 2
    ran.clear()
    results = rp.run_jobs(jobs(), network=None, workers=1, cache=cache)
    assert ran == [(30, 30)]  # only the run that was stopped
    assert len(results) == 3 and len(cache) == 3


def test_a_run_of_other_settings_is_not_read_back(ran, tmp_path):
    cache = rp.RunCache(tmp_path / "runs")
    rp.run_jobs(jobs()[:1], network=None, workers=1, cache=cache)
    other = rp.Job(RingScenario(22, 24), RunConfig(duration_s=60.0, qmax_veh_h=1500.0))
    rp.run_jobs([other], network=None, workers=1, cache=cache)
    assert ran == [(22, 24), (22, 24)]


def test_a_damaged_file_is_run_again(ran, tmp_path):
    cache = rp.RunCache(tmp_path / "runs")
    job = jobs()[0]
    rp.run_jobs([job], network=None, workers=1, cache=cache)
    cache.path(job).write_bytes(b"not a pickle")
    rp.run_jobs([job], network=None, workers=1, cache=cache)
    assert ran == [(22, 24), (22, 24)]


def test_progress_hears_of_every_run_with_the_kept_ones_marked(ran, tmp_path):
    cache = rp.RunCache(tmp_path / "runs")
    rp.run_jobs(jobs()[:1], network=None, workers=1, cache=cache)

    class Heard:
        def __init__(self):
            self.events = []

        def start(self, total, total_weight):
            self.events.append(("start", total, total_weight))

        def finished(self, job, result, done, *, cached):
            self.events.append((job.scenario.left, done, cached))

    heard = Heard()
    rp.run_jobs(jobs(), network=None, workers=1, cache=cache, progress=heard)
    assert heard.events[0] == ("start", 3, 60.0 + 60.0 + 60.0 * rp.VISION_WEIGHT)
    assert sorted(heard.events[1:]) == [(22, 1, True), (30, 3, False), (35, 2, False)]
