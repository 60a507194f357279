#!/usr/bin/env python3
"""A process estimator that does no work and parses nothing: it answers `start` with a hello
and each `scan` with the start pose, recognizing the messages by their first bytes. What is
left of a run's time with it is the protocol's own cost (benches/process.rs)."""

import sys

out = sys.stdout
for line in sys.stdin:
    if line.startswith('{"type":"start"'):
        out.write('{"type":"hello","protocol":1,"name":"null"}\n')
        out.flush()
    elif line.startswith('{"type":"scan"'):
        out.write('{"type":"estimate","pose":{"x":0.0,"y":0.0,"theta":0.0}}\n')
        out.flush()
    elif line.startswith('{"type":"end"'):
        break
