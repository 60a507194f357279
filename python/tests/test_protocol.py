"""The estimator package against the protocol: the run loop's handshake and estimates, its
messages valid under the committed JSON Schemas (schemas/, generated from the Rust types), its
geometry equal to the testbed's, and its refusals."""

import io
import json
import math
import pathlib

import jsonschema
import pytest

from mjslam_estimator import PROTOCOL, Estimator, compose, dropped, grid, new, pose, run, updated, wrap
from mjslam_estimator import ProtocolError

SCHEMAS = pathlib.Path(__file__).resolve().parents[2] / "schemas"


def schema(name):
    return json.loads((SCHEMAS / name).read_text())


DESCRIPTION = {
    "start": {"x": -1.5, "y": 2.5, "theta": 0.0},
    "robot": {"name": "diffbot", "wheel_radius": [0.05, 0.05], "track": 0.3,
              "ticks_per_revolution": [2048, 2048]},
    "encoders": {"rate": 100.0, "slip_std": 0.004, "lateral_slip_std": 0.0075, "tick_noise_std": 0.0},
    "lidar": {"mount": {"x": 0.0, "y": 0.0, "theta": 0.0}, "rate": 10.0, "beams": 360,
              "fov": 6.283185307179586, "range": [0.05, 8.0], "range_noise_std": 0.01,
              "range_noise_per_m": 0.0, "rotating": False},
    "features": ["point"],
    "known_correspondence": True,
    "mark_radius": 0.08,
}

MARKS = {
    "stamp_ns": 100000000,
    "sensor": {"x": 0.0, "y": 0.0, "theta": 0.0},
    "marks": [
        {"range": 2.0, "bearing": 0.5, "covariance": [[1e-4, 0.0], [0.0, 1e-6]], "id": "mark_1"},
        {"range": 2.4, "bearing": -0.3, "covariance": [[1e-4, 0.0], [0.0, 1e-6]], "id": "mark_2"},
    ],
}


def from_the_testbed():
    return [
        {"type": "start", "protocol": PROTOCOL, "description": DESCRIPTION},
        {"type": "odometry", "delta": {"start_ns": 0, "stamp_ns": 10000000, "dx": 0.01, "dy": 0.0,
                                       "dtheta": 0.001,
                                       "covariance": [[1e-6, 0, 0], [0, 1e-7, 0], [0, 0, 1e-6]]}},
        {"type": "scan", "stamp_ns": 100000000, "marks": MARKS, "lines": None},
        {"type": "end"},
    ]


class Marks(Estimator):
    name = "test estimator"
    version = "2"
    provides = {"covariance": True, "map": True, "decisions": True}

    def start(self, description):
        s = description["start"]
        self.x = (s["x"], s["y"], s["theta"])

    def odometry(self, delta):
        self.x = compose(self.x, (delta["dx"], delta["dy"], delta["dtheta"]))

    def scan(self, stamp_ns, marks, lines):
        decisions = [new("point", 0, 7), updated("point", 1, 3, 1.25)] if marks else []
        return {
            "pose": pose(*self.x),
            "covariance": [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-5]],
            "map": [{"id": 7, "kind": "point", "mean": [1.0, 2.0],
                     "covariance": [[1e-3, 0], [0, 1e-3]], "label": "mark_1"}],
            "decisions": decisions,
        }


def talk(estimator, messages):
    out = io.StringIO()
    scans = run(estimator, io.StringIO("".join(json.dumps(m) + "\n" for m in messages)), out)
    return scans, [json.loads(line) for line in out.getvalue().splitlines()]


def test_the_testbeds_messages_as_written_here_are_valid():
    # The fixtures above are what the testbed writes: check them against its schema first.
    for m in from_the_testbed():
        jsonschema.validate(m, schema("to_estimator.schema.json"))


def test_the_run_loop_answers_start_with_hello_and_each_scan_with_a_valid_estimate():
    scans, answers = talk(Marks(), from_the_testbed())
    assert scans == 1
    assert [a["type"] for a in answers] == ["hello", "estimate"]
    hello, estimate = answers
    assert hello == {"type": "hello", "protocol": 1, "name": "test estimator", "version": "2",
                     "provides": {"covariance": True, "map": True, "decisions": True},
                     "laser": False, "imu": False}
    for a in answers:
        jsonschema.validate(a, schema("from_estimator.schema.json"))
    # The pose moved by the one increment.
    assert estimate["pose"]["x"] == pytest.approx(-1.49, abs=1e-12)
    assert estimate["decisions"][1] == {"kind": "point", "index": 1, "decision": "updated",
                                        "feature": 3, "nis": 1.25}
    assert dropped("line", 4) == {"kind": "line", "index": 4, "decision": "dropped"}


class Smoother(Marks):
    provides = {"covariance": True, "map": True, "decisions": True, "grid": True, "trajectory": True}

    def scan(self, stamp_ns, marks, lines):
        estimate = super().scan(stamp_ns, marks, lines)
        estimate["grid"] = grid(0.05, (-1.0, 2.0), 3, 2, [-1, 0, 100, 65, 25, 30])
        return estimate

    def end(self):
        return {"trajectory": [{"stamp_ns": 0, "pose": pose(-1.5, 2.5, 0.0)},
                               {"stamp_ns": 100000000, "pose": pose(*self.x)}]}


def test_a_smoother_answers_end_with_its_final_trajectory_and_its_grid_is_valid():
    scans, answers = talk(Smoother(), from_the_testbed())
    assert scans == 1
    assert [a["type"] for a in answers] == ["hello", "estimate", "final"]
    for a in answers:
        jsonschema.validate(a, schema("from_estimator.schema.json"))
    assert answers[1]["grid"]["data"] == [-1, 0, 100, 65, 25, 30]
    assert answers[2]["trajectory"][1]["stamp_ns"] == 100000000
    # A grid of the wrong size is refused here, before it is sent.
    with pytest.raises(ValueError):
        grid(0.05, (0, 0), 2, 2, [0, 0, 0])


def test_an_invalid_estimate_fails_the_schema():
    bad = {"type": "estimate", "pose": {"x": 0, "y": 0}}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema("from_estimator.schema.json"))


def test_wrap_and_compose_are_the_testbeds():
    # src/geometry.rs: wrap_angle(-pi) = pi, wrap_angle(1.5 pi) = -0.5 pi, wrap_angle(7) = 7 - 2 pi.
    assert wrap(-math.pi) == math.pi
    assert wrap(1.5 * math.pi) == pytest.approx(-0.5 * math.pi, abs=1e-12)
    assert wrap(7.0) == pytest.approx(7.0 - 2.0 * math.pi, abs=1e-12)
    # (1, 2, 90°) (+) (1, 0, 0) = (1, 3, 90°); (0, 0, 0) (+) b = b.
    x, y, t = compose((1.0, 2.0, math.pi / 2), (1.0, 0.0, 0.0))
    assert (x, y, t) == pytest.approx((1.0, 3.0, math.pi / 2), abs=1e-12)
    assert compose((0.0, 0.0, 0.0), (0.3, -0.2, 0.1)) == (0.3, -0.2, 0.1)


def test_a_nan_is_refused_here_not_sent():
    class Nan(Marks):
        def scan(self, stamp_ns, marks, lines):
            return {"pose": pose(float("nan"), 0, 0)}

    with pytest.raises(ValueError):
        talk(Nan(), from_the_testbed())


def test_an_unknown_message_or_protocol_is_refused():
    with pytest.raises(ProtocolError):
        talk(Marks(), [{"type": "start", "protocol": 99, "description": DESCRIPTION}])
    with pytest.raises(ProtocolError):
        talk(Marks(), [{"type": "teleport"}])


IMU = {"type": "imu", "reading": {"stamp_ns": 4000000, "angular_velocity": [0.0, 0.0, 0.25],
                                  "linear_acceleration": [0.1, 0.0, 9.81],
                                  "angular_velocity_variance": 4.9e-6,
                                  "linear_acceleration_variance": 2.4e-4}}


def test_an_estimator_that_asks_for_the_imu_gets_each_reading_before_the_odometry():
    jsonschema.validate(IMU, schema("to_estimator.schema.json"))

    class Gyro(Marks):
        imu = True

        def start(self, description):
            super().start(description)
            self.seen = []

        def imu_reading(self, reading):
            self.seen.append(("imu", reading["angular_velocity"][2]))

        def odometry(self, delta):
            self.seen.append(("odometry", delta["stamp_ns"]))
            super().odometry(delta)

    g = Gyro()
    messages = from_the_testbed()
    messages.insert(1, IMU)
    scans, answers = talk(g, messages)
    assert scans == 1 and answers[0]["imu"] is True
    jsonschema.validate(answers[0], schema("from_estimator.schema.json"))
    assert g.seen == [("imu", 0.25), ("odometry", 10000000)]
