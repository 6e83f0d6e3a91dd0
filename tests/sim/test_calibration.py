"""The SUMO calibration sweep: a short run on the signal-free ring."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from numpy.testing import assert_allclose

from signalsight.sim.calibration import SweepSettings, run_calibration_sweep
from signalsight.traffic.greenshields import fit_greenshields

FREE_FLOW_KMH = 60.0  # the lane's speed limit, network.SPEED_LIMIT_MS


def make_settings(**overrides: object) -> SweepSettings:
    """A short sweep: a free-flow ring and a congested one, 20 s of samples each."""
    base: dict[str, object] = {
        "amounts": (20, 300),
        "warmup_s": 5.0,
        "duration_s": 20.0,
        "points_per_amount": 10_000,
    }
    return SweepSettings(**(base | overrides))  # type: ignore[arg-type]


@pytest.mark.sumo
def test_free_flow_at_the_limit_and_denser_rings_slower() -> None:
    calls: list[tuple[int, int]] = []
    samples = run_calibration_sweep(
        make_settings(disturbance_every_s=0.0), seed=1, progress=lambda d, t: calls.append((d, t))
    )
    free, dense = samples.amount == 20, samples.amount == 300
    assert free.sum() == 20 * 20 and dense.sum() == 300 * 20
    assert_allclose(samples.speed_kmh[free], FREE_FLOW_KMH, atol=0.1)
    # Krauss equilibrium at the ring's mean spacing: (s - length - minGap) / tau
    mean_spacing_m = samples.loop_length_m / 300
    assert_allclose(samples.spacing_m[dense].mean(), mean_spacing_m, rtol=1e-3)
    assert_allclose(
        np.median(samples.speed_kmh[dense]), (mean_spacing_m - 4.643 - 2.5) * 3.6, rtol=0.05
    )
    assert calls[-1][0] == calls[-1][1]


@pytest.mark.sumo
def test_disturbed_sweep_is_seeded_and_fits() -> None:
    settings = make_settings(amounts=(20, 120, 220, 320))
    first = run_calibration_sweep(settings, seed=3)
    again = run_calibration_sweep(settings, seed=3)
    assert_allclose(first.speed_kmh, again.speed_kmh)
    medians = [np.median(first.speed_kmh[first.amount == a]) for a in settings.amounts]
    assert medians[0] == pytest.approx(FREE_FLOW_KMH, abs=0.5)
    assert all(a > b for a, b in pairwise(medians))
    fit = fit_greenshields(first.speed_kmh, first.density_veh_km)
    assert 50 < fit.v_f_kmh < 90 and 100 < fit.k_j_veh_km < 150


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        pytest.param({"amounts": ()}, "at least one vehicle amount", id="no-amounts"),
        pytest.param({"amounts": (1,)}, "integer >= 2", id="lonely-vehicle"),
        pytest.param({"duration_s": 0.0}, "duration_s must be > 0", id="no-duration"),
        pytest.param({"position_jitter": 1.0}, r"position_jitter must be in \[0, 1\)",
                     id="jitter-overlaps"),
        pytest.param({"sample_every_s": 0.1}, "sample_every_s must be >= step_length_s",
                     id="sampling-below-step"),
    ],
)  # fmt: skip
def test_settings_reject_bad_values(overrides: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_settings(**overrides)


@pytest.mark.sumo
def test_too_many_vehicles_for_the_loop() -> None:
    with pytest.raises(ValueError, match="must fit on the 3050 m loop"):
        run_calibration_sweep(make_settings(amounts=(500,)))
