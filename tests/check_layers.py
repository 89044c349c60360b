"""Fails if a header of include/mpirl/ includes one of a layer it may not
depend on (the layering of docs/architecture.md).

    core <- nn <- rl <- irl, with data, envs and eval on core alone;
    reward on core, nn and data; rl on core, nn and data;
    irl on everything but envs; envs/box2d on core and envs;
    experiment (the runner's library half) on everything;
    the umbrella mpirl.hpp on anything.
"""
import pathlib
import re
import sys

ALLOWED = {
    "core": set(),
    "nn": {"core"},
    "data": {"core"},
    "envs": {"core"},
    "envs/box2d": {"core", "envs"},
    "eval": {"core"},
    "rl": {"core", "nn", "data"},
    "reward": {"core", "nn", "data"},
    "irl": {"core", "nn", "data", "rl", "reward", "eval"},
    "experiment": {"core", "nn", "data", "envs", "envs/box2d", "eval", "rl", "reward", "irl"},
}


def layer_of(rel):
    if rel.startswith("envs/box2d/"):
        return "envs/box2d"
    return rel.split("/")[0] if "/" in rel else None  # None: the umbrella header


root = pathlib.Path(sys.argv[1]) / "include" / "mpirl"
bad = []
checked = 0
for header in sorted(root.rglob("*.hpp")):
    rel = header.relative_to(root).as_posix()
    layer = layer_of(rel)
    if layer is None:
        continue
    if layer not in ALLOWED:
        bad.append(f"{rel}: layer '{layer}' is not in the layering table (tests/check_layers.py)")
        continue
    for line_no, line in enumerate(header.read_text().splitlines(), 1):
        m = re.match(r'\s*#\s*include\s+"mpirl/([^"]+)"', line)
        if not m:
            continue
        checked += 1
        dep = layer_of(m.group(1))
        if dep is None:
            bad.append(f"{rel}:{line_no}: includes the umbrella header mpirl/{m.group(1)}")
        elif dep != layer and dep not in ALLOWED[layer]:
            bad.append(f"{rel}:{line_no}: {layer}/ includes {m.group(1)} ({dep}/ is not below {layer}/)")
if bad:
    sys.exit("layering violations:\n  " + "\n  ".join(bad))
print(f"{checked} includes checked, every one points down")
