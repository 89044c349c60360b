"""Fails if a ctest test of the build folder given has no TIMEOUT property.

A hanging test without one would stall the whole suite. Reads the test list
as ctest reports it (--show-only=json-v1), so the tests Catch2 discovers at
test time are checked too.
"""
import json
import subprocess
import sys

ctest, build = sys.argv[1], sys.argv[2]
out = subprocess.run([ctest, "--show-only=json-v1"], cwd=build, check=True, capture_output=True, text=True).stdout
tests = json.loads(out)["tests"]
if not tests:
    sys.exit(f"no tests listed in {build}")
missing = [t["name"] for t in tests if not any(p["name"] == "TIMEOUT" for p in t.get("properties", []))]
if missing:
    sys.exit(f"{len(missing)} of {len(tests)} tests have no TIMEOUT: " + "; ".join(missing[:20]))
print(f"all {len(tests)} tests have a TIMEOUT")
