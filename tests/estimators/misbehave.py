#!/usr/bin/env python3
"""A process estimator that misbehaves on its first scan, as argv[1] says, after writing its pid
to argv[2] (for the tests of src/process.rs: tests/suite/process.rs)."""

import os
import signal
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
from mjslam_estimator import Estimator, pose, run  # noqa: E402

mode, pidfile = sys.argv[1], sys.argv[2]
with open(pidfile, "w") as f:
    f.write(str(os.getpid()))


class Misbehaving(Estimator):
    name = "misbehaving"
    provides = {"covariance": True, "map": False, "decisions": True,
                "grid": mode in ("no-grid", "bad-grid", "huge-grid"),
                "trajectory": mode == "final-out-of-order"}

    def start(self, description):
        self.start_pose = description["start"]
        if mode == "hang-at-start":
            time.sleep(1000)

    def scan(self, stamp_ns, marks, lines):
        ok = {"pose": self.start_pose, "covariance": [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]],
              "decisions": []}
        if mode == "exit":
            sys.exit(3)
        if mode == "signal":
            os.kill(os.getpid(), signal.SIGKILL)
        if mode == "hang":
            time.sleep(1000)
        if mode == "slow":
            time.sleep(0.05)
            return ok
        if mode == "malformed":
            sys.stdout.write("this is not json\n")
            sys.stdout.flush()
            return ok
        if mode == "wrong-type":
            sys.stdout.write('{"type": "hello", "protocol": 1, "name": "again"}\n')
            sys.stdout.flush()
            return ok
        if mode == "nan":
            sys.stdout.write('{"type": "estimate", "pose": {"x": NaN, "y": 0, "theta": 0}}\n')
            sys.stdout.flush()
            return ok
        if mode == "not-psd":
            ok["covariance"] = [[1, 0, 0], [0, -1, 0], [0, 0, 1]]
        if mode == "not-symmetric":
            ok["covariance"] = [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]
        if mode == "bad-index":
            ok["decisions"] = [{"kind": "point", "index": 99, "decision": "dropped"}]
        if mode == "no-covariance":
            del ok["covariance"]
        if mode == "bad-grid":
            ok["grid"] = {"resolution": 0.05, "origin": [0, 0], "width": 2, "height": 2, "data": [0, 0, 100]}
        if mode == "huge-grid":
            ok["grid"] = {"resolution": 0.05, "origin": [0, 0], "width": 100000, "height": 100000, "data": []}
        sys.stderr.write("answering scan %d\n" % stamp_ns)
        return ok

    def end(self):
        p = self.start_pose
        return {"trajectory": [{"stamp_ns": 2, "pose": p}, {"stamp_ns": 1, "pose": p}]}


run(Misbehaving())
