"""Many targets in the ROS graph: the PointCloud2 conversions, the orchestrator's overrides, and one
lockstep run whose tracks equal the offline ``simulate_multi`` of its own params file bit for bit."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField
from visualization_msgs.msg import Marker, MarkerArray

from uavtrack_msgs_py import clouds, markers, topics
from uavtrack_msgs_py.cdr import CdrError
from uavtrack_msgs_py.stamps import step_stamp
from uavtrack_tools.ros.domains import claim_domain_id, isolated_environment

from .helpers import run_system, summary

finite = st.floats(min_value=-1e7, max_value=1e7, allow_nan=False, allow_infinity=False)
steps = st.integers(min_value=0, max_value=10**6)


def reference_cloud(stamp_step, frame, fields, rows) -> PointCloud2:
    """The PointCloud2 built field by field from its definition."""
    msg = PointCloud2()
    msg.header.stamp = step_stamp(stamp_step, 1.0)
    msg.header.frame_id = frame
    msg.height, msg.width = 1, len(rows)
    msg.fields = [PointField(name=name, offset=8 * j, datatype=PointField.FLOAT64, count=1)
                  for j, name in enumerate(fields)]
    msg.is_bigendian, msg.point_step, msg.row_step = False, 8 * len(fields), 8 * len(fields) * len(rows)
    msg.data = np.asarray(rows, dtype="<f8").tobytes()
    msg.is_dense = True
    return msg


def same(data: bytes, expected) -> bool:
    reference = serialize_message(expected)
    return len(data) == len(reference) and \
        repr(deserialize_message(data, type(expected))) == repr(deserialize_message(reference, type(expected)))


@given(st.lists(st.tuples(finite, finite), max_size=6), steps, st.integers(0, 7))
def test_echoes_round_trip_and_equal_rclpy(echoes, k, index):
    values = np.array(echoes, dtype=float).reshape(-1, 2)
    data = clouds.echoes_cdr(index, values, k, 1.0)
    assert same(data, reference_cloud(k, topics.uav_frame(index), clouds.ECHO_FIELDS, values))
    back, step, frame = clouds.echoes_from_cdr(data, 1.0)
    assert step == k and frame == topics.uav_frame(index) and np.array_equal(back, values)
    assert np.array_equal(clouds.echoes_from_cdr(clouds.cloud_bytes(clouds.cloud_message(data)), 1.0)[0], values)


@given(st.lists(st.tuples(finite, finite, finite, finite), max_size=5), steps)
def test_truth_and_tracks_round_trip(rows, k):
    rng = np.random.default_rng(len(rows))
    states = np.array(rows, dtype=float).reshape(-1, 4)
    ids = np.arange(len(rows)) * 3 + 1
    ids_back, states_back, step = clouds.targets_truth_from_cdr(clouds.targets_truth_cdr(ids, states, k, 1.0), 1.0)
    assert step == k and np.array_equal(ids_back, ids) and np.array_equal(states_back, states)
    a = rng.normal(size=(len(rows), 4, 4))
    covs = a @ a.transpose(0, 2, 1)
    confirmed = rng.random(len(rows)) < 0.5
    data = clouds.tracks_cdr(ids, states, covs, confirmed, k, 1.0)
    expected_rows = [[s[0], s[1], 0.0, s[2], s[3], i, c, *[p[r, q] for r in range(4) for q in range(r, 4)]]
                     for s, i, c, p in zip(states, ids, confirmed, covs)]
    assert same(data, reference_cloud(k, topics.MAP_FRAME, clouds.TRACK_FIELDS, np.reshape(expected_rows, (-1, 17))))
    t = clouds.tracks_from_cdr(data, 1.0)
    assert t.step == k and np.array_equal(t.ids, ids) and np.array_equal(t.states, states)
    assert np.array_equal(t.covariances, covs) and np.array_equal(t.confirmed, confirmed)


def test_cloud_of_other_fields_is_refused():
    data = clouds.echoes_cdr(0, np.zeros((2, 2)), 3, 1.0)
    with pytest.raises(CdrError, match="fields"):
        clouds.tracks_from_cdr(data, 1.0)
    with pytest.raises(CdrError):
        clouds.echoes_from_cdr(data[:-20], 1.0)


def test_markers_parse():
    from uavtrack_core.multitarget.tracker import StepTracks

    tracks = StepTracks(np.array([4, 7]), np.array([[0.0, 1.0, 2.0, 3.0], [100.0, 50.0, 0.0, 0.0]]),
                        np.stack([np.diag([400.0, 100.0, 1.0, 1.0])] * 2), np.array([True, False]), deleted=(2,))
    msg = deserialize_message(markers.tracks_markers_cdr(tracks, np.zeros((3, 2)), np.zeros(3), 5, 1.0), MarkerArray)
    kinds = [(m.ns, m.id, m.type, m.action) for m in msg.markers]
    assert ("tracks", 7, Marker.LINE_STRIP, Marker.ADD) in kinds and ("track_ids", 4, Marker.TEXT_VIEW_FACING,
                                                                        Marker.ADD) in kinds
    assert ("tracks", 2, Marker.SPHERE, Marker.DELETE) in kinds and len(msg.markers) == 2 * 2 + 2 + 3
    ellipse = np.array([(p.x, p.y) for p in msg.markers[0].points])
    assert np.allclose(np.max(ellipse, axis=0), [40.0, 21.0]) and np.allclose(ellipse[0], ellipse[-1])
    assert msg.markers[1].text == "track 4"
    truth = deserialize_message(markers.targets_markers_cdr([0, 1], np.zeros((2, 4)), [5], 2, 1.0), MarkerArray)
    assert [(m.ns, m.id, m.action) for m in truth.markers][-2:] == [("targets", 5, Marker.DELETE),
                                                                     ("target_ids", 5, Marker.DELETE)]


def test_multi_target_topics():
    graph = topics.all_topics(2, multi_target=True)
    assert topics.TARGETS_TRACKS in graph and "/uav2/echoes" in graph
    assert not set(graph) & {topics.TARGET_TRUTH, topics.TARGET_ESTIMATE, "/uav1/measurement"}
    assert topics.all_topics(2) == topics.all_topics(2, False) and topics.TARGETS_TRUTH not in topics.all_topics(2)


@pytest.mark.parametrize("args, key", [(("--targets", "0"), "--targets"),
                                       (("--detection-probability", "0"), "measurement.detection_probability"),
                                       (("--detection-probability", "1.5"), "measurement.detection_probability"),
                                       (("--clutter-rate", "-1"), "measurement.clutter_rate")])
def test_bad_overrides_exit_2(tmp_path, args, key):
    out = tmp_path / "run"
    result = run_system(dict(os.environ, ROS_DOMAIN_ID="0"), out, *args, timeout=60)     # refused before ROS
    assert result.returncode == 2 and key in result.stderr and not out.exists(), result.stderr


STEPS = 60


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    claim = claim_domain_id()
    try:
        env = isolated_environment(claim.domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        out = tmp_path_factory.mktemp("many") / "run"
        result = run_system(env, out, "--targets", "3", "--uavs", "4", "--detection-probability", "0.9",
                            "--clutter-rate", "2", "--steps", str(STEPS), "--seed", "2", timeout=180)
        assert result.returncode == 0, result.stdout + result.stderr
        yield out
    finally:
        claim.release()


def test_lockstep_tracks_equal_offline(lockstep_run):
    from uavtrack_core.multitarget.simulation import simulate_multi
    from uavtrack_core.scenario import load_scenario
    from uavtrack_tools.bag import iter_raw_messages

    recorded = {}
    for m in iter_raw_messages(lockstep_run / "bag", topics=[topics.TARGETS_TRACKS]):
        t = clouds.tracks_from_cdr(m.message, 1.0)
        recorded[t.step] = t
    assert sorted(recorded) == list(range(STEPS + 1))
    offline = simulate_multi(load_scenario(lockstep_run / "params.yaml"))
    assert offline.steps == STEPS
    for k, expected in enumerate(offline.tracks):
        got = recorded[k]
        assert np.array_equal(got.ids, expected.ids), k
        assert np.array_equal(got.states, expected.states), k          # bit for bit
        assert np.array_equal(got.confirmed, expected.confirmed), k
        upper = np.triu_indices(4)                  # the message carries the upper triangle
        assert np.array_equal(got.covariances[:, upper[0], upper[1]], expected.covariances[:, upper[0], upper[1]]), k
    assert sum(len(t.ids) for t in recorded.values()) > STEPS      # something was tracked


def test_lockstep_summary_has_the_figures(lockstep_run):
    s = summary(lockstep_run)
    assert s["complete"] and s["steps_completed"] == STEPS and s["targets"] == 3 and s["uavs"] == 4
    for key in ("gospa_mean", "ospa_mean", "gospa_over_known_association", "targets_tracked_fraction",
                "step_ms_median", "update_ms_median"):
        assert np.isfinite(s[key]) and s[key] >= 0, key
    assert isinstance(s["false_tracks"], int) and isinstance(s["track_swaps"], int)
    assert s["bag_message_counts"]["/uav1/echoes"] == STEPS and topics.TARGET_ESTIMATE not in s["bag_message_counts"]
