"""The camera's view of an approach: the lane ruler, speeds from tracks, queues, occupancy; and
the ablation knobs of the vision sensor (missed detections, latency)."""

from __future__ import annotations

import numpy as np
import pytest
import supervision as sv

from signalsight.sim.approach_eval import ApproachErrors, match_arrivals
from signalsight.traffic.measurements import Approaching, LaneApproach
from signalsight.vision.approach import CENTRE_TO_FRONT_M, ApproachEstimator, LaneRuler, lane_ruler
from signalsight.vision.camera import (
    CameraIntrinsics,
    LaneGeometry,
    lane_point_from_end,
    place_camera,
    project_points,
)
from signalsight.vision.sensor import MissingDetector, VisionConfig

# a ruler along the image's y axis: y = 300 px at the stop line, 10 px per metre upstream
RULER = LaneRuler(tuple((320.0, 300.0 - 10.0 * d) for d in range(0, 31)), tuple(range(0, 31)))


def _px(d_centre_m: float) -> list[float]:
    return [320.0, 300.0 - 10.0 * d_centre_m]


def test_ruler_reads_distances_between_and_beside_its_marks():
    got = RULER.distance_m(np.array([[320.0, 255.0], [330.0, 100.0], [320.0, 400.0]]))
    assert got == pytest.approx([4.5, 20.0, 0.0])


def test_ruler_needs_points_with_distances():
    with pytest.raises(ValueError):
        LaneRuler(((0.0, 0.0),), (0.0,))


def test_ruler_of_a_real_camera_inverts_the_projection():
    lane = LaneGeometry("north", ((0.0, 100.0), (0.0, 0.0)), 3.2)
    camera = place_camera(lane, CameraIntrinsics(640, 360))
    ruler = lane_ruler(camera, lane, 60.0)
    for d in (3.0, 17.5, 42.0):
        xy = lane_point_from_end(lane, d)
        uv, _ = project_points(camera, np.array([[xy[0], xy[1], 0.7]]))
        assert ruler.distance_m(uv)[0] == pytest.approx(d, abs=0.2)


def _feed(est: ApproachEstimator, track: int, d_front: list[float], dt: float = 0.2) -> None:
    for k, d in enumerate(d_front):
        est.update(k * dt, np.array([_px(d + CENTRE_TO_FRONT_M)]), np.array([track]))


def test_a_moving_track_has_its_speed_and_arrival():
    est = ApproachEstimator(RULER)
    _feed(est, 7, [20.0 - 2.0 * k for k in range(8)])  # 10 m/s towards the line
    a = est.read(1.4)
    assert a.halted_veh == 0
    (v,) = a.approaching
    assert v.distance_m == pytest.approx(6.0)
    assert v.speed_m_s == pytest.approx(10.0)
    assert v.eta_s == pytest.approx(0.6)


def test_a_standing_track_is_queued_and_occupies_the_stop_zone():
    est = ApproachEstimator(RULER)
    _feed(est, 3, [1.0] * 10)
    a = est.read(2.0)
    assert a.halted_veh == 1 and not a.approaching
    assert a.queue_m == pytest.approx(1.0 + 2 * CENTRE_TO_FRONT_M)
    assert a.occupancy == 1.0
    assert est.read(2.2).occupancy == 0.0  # no frame since the last read


def test_new_and_unconfirmed_tracks_count_as_moving_and_old_ones_are_forgotten():
    est = ApproachEstimator(RULER)
    est.update(0.0, np.array([_px(15.0)]), np.array([-1]))
    a = est.read(0.0)
    assert len(a.approaching) == 1 and a.halted_veh == 0
    est.update(5.0, np.zeros((0, 2)), np.zeros(0, dtype=int))
    assert est.read(5.0).approaching == ()


def _two_queued_then(est: ApproachEstimator, last: dict[int, float]) -> None:
    """Cars 1 and 2 halted 0 and 8 m from the line for 2 s, then a frame with ``last`` only."""
    for k in range(10):
        est.update(
            k * 0.2,
            np.array([_px(0.0 + CENTRE_TO_FRONT_M), _px(8.0 + CENTRE_TO_FRONT_M)]),
            np.array([1, 2]),
        )
    ids = list(last)
    est.update(
        2.0,
        np.array([_px(last[i] + CENTRE_TO_FRONT_M) for i in ids]).reshape(-1, 2),
        np.array(ids, dtype=int),
    )


def test_a_halted_vehicle_missed_in_one_frame_is_still_queued():
    est = ApproachEstimator(RULER)
    _two_queued_then(est, {1: 0.0})  # the detector missed car 2 in the latest frame
    a = est.read(2.0)
    assert a.halted_veh == 2
    assert a.queue_m == pytest.approx(8.0 + 2 * CENTRE_TO_FRONT_M)
    for k in range(11, 19):
        est.update(k * 0.2, np.array([_px(0.0 + CENTRE_TO_FRONT_M)]), np.array([1]))
    assert est.read(3.6).halted_veh == 1  # car 2 unseen for 1.6 s: gone


def test_a_vehicle_gone_from_the_stop_zone_after_a_crossing_is_not_held():
    est = ApproachEstimator(RULER)
    _two_queued_then(est, {2: 8.0})  # car 1 left the line and the lane counted a crossing
    est.crossed(2.0)
    a = est.read(2.0)
    assert a.halted_veh == 1
    assert a.queue_m == pytest.approx(8.0 + 2 * CENTRE_TO_FRONT_M)


def test_a_held_vehicle_seen_again_under_a_new_id_is_one_vehicle():
    est = ApproachEstimator(RULER)
    _two_queued_then(est, {1: 0.0, 9: 8.0})  # car 2 back as track 9: a new id, no speed yet
    a = est.read(2.0)
    assert a.halted_veh + len(a.approaching) == 2


def test_a_moving_vehicle_missed_in_one_frame_moves_on_and_is_gone_past_the_line():
    est = ApproachEstimator(RULER)
    _feed(est, 7, [20.0 - 2.0 * k for k in range(8)])  # 10 m/s, 6 m out at 1.4 s
    est.update(1.6, np.zeros((0, 2)), np.zeros(0, dtype=int))
    (v,) = est.read(1.6).approaching
    assert v.distance_m == pytest.approx(4.0) and v.speed_m_s == pytest.approx(10.0)
    est.update(2.2, np.zeros((0, 2)), np.zeros(0, dtype=int))
    assert est.read(2.2).approaching == ()  # 8 m in 0.8 s: across the line


def test_time_since_the_last_crossing():
    est = ApproachEstimator(RULER)
    assert est.read(1.0).since_crossing_s == float("inf")
    est.crossed(3.0)
    assert est.read(4.5).since_crossing_s == pytest.approx(1.5)


def test_arrivals_are_matched_one_to_one_by_distance():
    seen = LaneApproach(approaching=(Approaching(10.0, 10.0), Approaching(11.0, 10.0)))
    true = LaneApproach(approaching=(Approaching(10.5, 10.0),))
    errors, missed, unmatched = match_arrivals(seen, true)
    assert errors == [pytest.approx(0.05)] and missed == 0 and unmatched == 1


def test_approach_errors_summary():
    errs = ApproachErrors()
    errs.add({"a": LaneApproach(halted_veh=2)}, {"a": LaneApproach(halted_veh=3)})
    errs.add({}, {"a": LaneApproach(halted_veh=1)})
    s = errs.summary()
    assert s["samples"] == 2
    assert s["queue_veh_mae"] == 1.0
    assert s["mean_true_queue_veh"] == 2.0
    assert s["mean_seen_queue_veh"] == 1.0  # the bias the MAE hides: it reads short


class _Boxes:
    name = "boxes"
    config = None

    def detect(self, frame):
        return sv.Detections(xyxy=np.tile([0.0, 0.0, 10.0, 10.0], (1000, 1)))

    def detect_batch(self, frames):
        return [self.detect(f) for f in frames]


def test_missing_detector_loses_about_its_rate_reproducibly():
    a = MissingDetector(_Boxes(), 0.1, seed=4)
    b = MissingDetector(_Boxes(), 0.1, seed=4)
    kept = len(a.detect(None))
    assert 850 < kept < 950
    assert kept == len(b.detect(None))
    assert len(MissingDetector(_Boxes(), 0.0).detect(None)) == 1000


@pytest.mark.parametrize("kw", [{"miss_rate": 1.0}, {"miss_rate": -0.1}, {"latency_s": -1.0}])
def test_vision_config_refuses_impossible_ablations(kw):
    with pytest.raises(ValueError):
        VisionConfig(**kw)
