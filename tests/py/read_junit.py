"""Reads a JUnit XML file with the PyPI `junitparser` and prints its test cases as JSON:
suite, name, passed, and the failure message of each."""
import json
import sys

from junitparser import JUnitXml

cases = []
for suite in JUnitXml.fromfile(sys.argv[1]):
    for case in suite:
        failures = [r.message for r in case.result]
        cases.append({"suite": suite.name, "name": case.name, "passed": case.is_passed,
                      "messages": failures})
print(json.dumps(cases))
