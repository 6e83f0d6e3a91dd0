"""Per-vehicle junction metrics from SUMO's tripinfo records."""

import pytest

from signalsight.sim.trips import trip_metrics

TRIPS = """<tripinfos>
  <tripinfo id="early" depart="10.00" departDelay="0.00" arrival="50.00" duration="40.00"
            routeLength="400.00" waitingTime="9.00" waitingCount="1" timeLoss="12.00"/>
  <tripinfo id="a" depart="120.00" departDelay="2.00" arrival="170.00" duration="50.00"
            routeLength="500.00" waitingTime="10.00" waitingCount="1" timeLoss="20.00"/>
  <tripinfo id="b" depart="130.00" departDelay="0.00" arrival="-1.00" duration="70.00"
            routeLength="350.00" waitingTime="30.00" waitingCount="2" timeLoss="40.00"/>
  <tripinfo id="c" depart="-1.00" departDelay="50.00" arrival="-1.00" duration="-1"
            routeLength="0" waitingTime="0" waitingCount="0" timeLoss="0"/>
</tripinfos>
"""


def test_trip_metrics_count_after_the_warmup_with_departure_delays(tmp_path):
    path = tmp_path / "tripinfo.xml"
    path.write_text(TRIPS)
    m = trip_metrics(path, measured_from_s=100.0, end_s=200.0, stop_line_passes=5)
    assert (m.vehicles_departed, m.vehicles_arrived, m.vehicles_waiting_to_enter) == (2, 1, 1)
    # a: 20 + 2 s to enter; b: 40 still driving; c: waited 50 s and never got in
    assert m.mean_time_loss_s == pytest.approx((22.0 + 40.0 + 50.0) / 3)
    assert m.mean_waiting_time_s == pytest.approx(20.0)
    assert m.mean_stops == pytest.approx(1.5)
    assert m.mean_speed_kmh == pytest.approx((10.0 + 5.0) / 2 * 3.6)
    assert m.throughput_veh_h == pytest.approx(5 / 100.0 * 3600.0)
    assert m.p95_time_loss_s >= 40.0


def test_resco_delay_counts_every_vehicle_of_the_run_as_rescos_readxml(tmp_path):
    """RESCO's average trip delay (its utils/readXML.py): timeLoss + departDelay of every
    vehicle, warm-up included; one never inserted counts from its scheduled departure on."""
    path = tmp_path / "tripinfo.xml"
    path.write_text(TRIPS)
    m = trip_metrics(path, measured_from_s=100.0, end_s=200.0, stop_line_passes=5)
    assert m.vehicles == 4
    assert m.resco_delay_s == pytest.approx((12.0 + 22.0 + 40.0 + 50.0) / 4)
    assert m.mean_time_loss_s != pytest.approx(m.resco_delay_s)  # the warm-up is left out there
