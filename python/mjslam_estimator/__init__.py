"""Write an estimator for the mjslam testbed in Python.

The testbed runs the estimator as a child process and speaks the process protocol (version 1;
``src/protocol.rs`` in the repository, JSON Schemas in ``schemas/``) over its stdin and stdout,
one JSON object per line:

- ``start`` (the protocol's version and a description of the robot and its sensors as the
  robot's software believes them) -> the estimator answers ``hello`` (its name, version, what
  its estimates provide, whether it wants raw laser scans and IMU readings);
- ``odometry`` (an increment with its covariance, in the robot frame at its start),
  ``laser`` (a raw scan, if wanted) and ``imu`` (an IMU reading, if wanted and the robot has
  an IMU): no answer;
- ``scan`` (the scan's marks and lines as the testbed's perception gives them) -> ``estimate``
  (the pose, and whatever it provides of covariance, map, decisions, and its occupancy grid
  when it builds one: see :func:`grid`);
- ``end`` -> a smoother (``provides["trajectory"]``) answers ``final`` (its final trajectory,
  from :meth:`Estimator.end`); then the loop returns.

Subclass :class:`Estimator`, override what you need, and call :func:`run` with an instance.
Angles are radians, lengths metres, times integer nanoseconds; poses are ``{"x", "y",
"theta"}`` objects on the wire (:func:`pose` makes one); matrices are row-major lists of rows.
"""

import json
import math
import sys

PROTOCOL = 1

__all__ = [
    "PROTOCOL",
    "Estimator",
    "run",
    "compose",
    "wrap",
    "pose",
    "grid",
    "updated",
    "new",
    "dropped",
]


class ProtocolError(Exception):
    """The testbed sent something this package does not understand."""


class Estimator:
    """An estimator: override :meth:`scan` (required) and the others as needed.

    Class attributes say what the ``hello`` answer says: ``name``, ``version``, ``provides``
    (a dict of ``covariance``, ``map``, ``decisions``, ``grid``, ``trajectory`` booleans: what
    the estimates hold, and whether :meth:`end` gives a final trajectory) and ``laser``
    (whether raw scans are wanted), ``imu`` (whether IMU readings are wanted).
    """

    name = "python estimator"
    version = "0"
    provides = {"covariance": False, "map": False, "decisions": False}
    laser = False
    imu = False

    def start(self, description):
        """The run's start: ``description`` as the protocol's ``start`` message holds it."""

    def odometry(self, delta):
        """An odometry increment: ``dx``, ``dy``, ``dtheta``, ``covariance`` (3x3), stamps."""

    def laser_scan(self, scan):
        """A raw laser scan (only when ``laser`` is true)."""

    def imu_reading(self, reading):
        """An IMU reading (only when ``imu`` is true): ``angular_velocity`` (rad/s) and
        ``linear_acceleration`` (m/s²) in the IMU frame, their white-noise variances, the
        stamp; it comes before the odometry increment that ends at or after it."""

    def scan(self, stamp_ns, marks, lines):
        """One scan's observations (``marks``/``lines``: the testbed's PointScan/LineScan
        dicts, or None). Returns the estimate: a dict with ``pose`` (see :func:`pose`) and,
        as provided, ``covariance`` (3x3), ``map`` (a list of features: ``id``, ``kind``,
        ``mean``, ``covariance``, optional ``label``) and ``decisions`` (one per observation,
        see :func:`updated`, :func:`new`, :func:`dropped`)."""
        raise NotImplementedError("an estimator answers each scan with an estimate")

    def end(self):
        """The run is over. A smoother (``provides["trajectory"]``) returns its last word: a
        dict with ``trajectory``, a time-ordered list of ``{"stamp_ns", "pose"}`` (the testbed
        maps every raw scan again from the pose at its step), and optionally ``grid``."""
        return None


def _write(out, message):
    # allow_nan=False: a NaN or an infinity is an error here, not a malformed line there.
    out.write(json.dumps(message, allow_nan=False, separators=(",", ":")))
    out.write("\n")
    out.flush()


def run(estimator, stdin=None, stdout=None):
    """Speaks the protocol for ``estimator`` until the testbed says ``end`` (or closes the
    pipe). Returns the number of scans answered."""
    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    scans = 0
    for line in stdin:
        if not line.strip():
            continue
        message = json.loads(line)
        kind = message.get("type")
        if kind == "start":
            if message.get("protocol") != PROTOCOL:
                raise ProtocolError(
                    "the testbed speaks protocol %r, this package %d"
                    % (message.get("protocol"), PROTOCOL)
                )
            estimator.start(message["description"])
            _write(
                stdout,
                {
                    "type": "hello",
                    "protocol": PROTOCOL,
                    "name": estimator.name,
                    "version": estimator.version,
                    "provides": dict(estimator.provides),
                    "laser": bool(estimator.laser),
                    "imu": bool(estimator.imu),
                },
            )
        elif kind == "odometry":
            estimator.odometry(message["delta"])
        elif kind == "laser":
            estimator.laser_scan(message["scan"])
        elif kind == "imu":
            estimator.imu_reading(message["reading"])
        elif kind == "scan":
            estimate = dict(estimator.scan(message["stamp_ns"], message.get("marks"), message.get("lines")))
            estimate["type"] = "estimate"
            _write(stdout, estimate)
            scans += 1
        elif kind == "end":
            if estimator.provides.get("trajectory"):
                final = dict(estimator.end() or {"trajectory": []})
                final["type"] = "final"
                _write(stdout, final)
            else:
                estimator.end()
            break
        else:
            raise ProtocolError("unknown message type %r" % (kind,))
    return scans


def wrap(angle):
    """The angle in (-pi, pi] (computed as the testbed computes it, to the bit)."""
    two_pi = 2.0 * math.pi
    w = angle - two_pi * math.floor((angle + math.pi) / two_pi)
    return w + two_pi if w <= -math.pi else w


def compose(a, b):
    """``a (+) b`` of two planar poses given as (x, y, theta) sequences: ``b`` expressed in
    ``a``'s frame, moved into ``a``'s parent frame."""
    s, c = math.sin(a[2]), math.cos(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap(a[2] + b[2]))


def pose(x, y, theta):
    """A pose as the protocol writes it."""
    return {"x": float(x), "y": float(y), "theta": float(theta)}


def grid(resolution, origin, width, height, data):
    """An occupancy grid as the protocol writes it (``nav_msgs/OccupancyGrid``'s terms): cells
    of side ``resolution`` m, cell (0, 0)'s lower-left corner at ``origin`` (x, y) in the map
    frame, ``data`` the ``width * height`` cells row by row from the lowest y, each -1
    (unknown) or 0-100 (the probability, percent, that it is occupied)."""
    data = [int(v) for v in data]
    if len(data) != width * height:
        raise ValueError("grid: %d cells for %d x %d" % (len(data), width, height))
    return {"resolution": float(resolution), "origin": [float(origin[0]), float(origin[1])],
            "width": int(width), "height": int(height), "data": data}


def updated(kind, index, feature, nis):
    """The decision: observation ``index`` of ``kind`` (``"point"`` or ``"line"``) updated
    feature ``feature`` with this NIS."""
    return {"kind": kind, "index": index, "decision": "updated", "feature": int(feature), "nis": float(nis)}


def new(kind, index, feature):
    """The decision: observation ``index`` started feature ``feature``."""
    return {"kind": kind, "index": index, "decision": "new", "feature": int(feature)}


def dropped(kind, index):
    """The decision: observation ``index`` was not used."""
    return {"kind": kind, "index": index, "decision": "dropped"}
