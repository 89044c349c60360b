#!/usr/bin/env bash
# Runs benchmarks/bench_rl.cpp (PPO update, PPO and SAC whole loops, one and
# two threads) and the PyTorch PPO update (benchmarks/pytorch/
# bench_ppo_update.py, one and two threads) back to back, and prints one
# Markdown report: machine and load, both sides' median wall and CPU times,
# and the ratio against the target of docs/benchmarks.md (the one-thread
# update at least 3.5x faster than PyTorch at its best).
#
# Usage: benchmarks/run_rl_vs_pytorch.sh [BUILD_DIR]
#   BUILD_DIR  a Release build with bench_rl built; default build/release
# Environment: PYTHON (interpreter with torch; default /usr/bin/python3),
#   REPS (Google Benchmark repetitions, default 5), PT_MIN_TIME (seconds per
#   PyTorch variant, default 5), PT_THREADS (torch thread counts, default
#   "1"; "1 2" adds the two-thread run, which takes minutes on a loaded
#   machine), OUT_DIR (keep the JSON files there).
#
# PyTorch runs twice: in the environment as it is, and at its best, with
# OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE unset and glibc's allocator told to
# keep memory. Each torch thread count t runs in a process of its own with
# OPENBLAS_NUM_THREADS=t and OMP_NUM_THREADS=t (torch.set_num_threads does
# not reach OpenBLAS's own pool, which otherwise runs products on both
# cores), as run_nn_vs_pytorch.sh does. Only these commands change the
# environment.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
build="${1:-$root/build/release}"
python="${PYTHON:-/usr/bin/python3}"
reps="${REPS:-5}"
pt_min_time="${PT_MIN_TIME:-5}"
read -r -a pt_threads <<< "${PT_THREADS:-1}"
out="${OUT_DIR:-$(mktemp -d)}"
mkdir -p "$out"

bench="$build/benchmarks/bench_rl"
if [[ ! -x "$bench" ]]; then
  echo "error: $bench not found; build it first, e.g." >&2
  echo "  cmake --preset release && cmake --build build/release --target bench_rl" >&2
  exit 1
fi

best_env=(env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE
          MALLOC_MMAP_THRESHOLD_=4294967296 MALLOC_TRIM_THRESHOLD_=17179869184 MALLOC_TOP_PAD_=268435456)

load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
echo "running mpirl ($bench) ..." >&2
"$bench" --benchmark_min_time=2 --benchmark_repetitions="$reps" --benchmark_report_aggregates_only=true \
  --benchmark_format=json > "$out/mpirl.json"
for t in "${pt_threads[@]}"; do
  pin=(OPENBLAS_NUM_THREADS="$t" OMP_NUM_THREADS="$t")
  echo "running PyTorch on $t thread(s), environment as it is ..." >&2
  env "${pin[@]}" "$python" "$here/pytorch/bench_ppo_update.py" --min-time "$pt_min_time" --threads "$t" \
    > "$out/torch_default_t$t.json"
  echo "running PyTorch on $t thread(s) at its best ..." >&2
  "${best_env[@]}" "${pin[@]}" "$python" "$here/pytorch/bench_ppo_update.py" --min-time "$pt_min_time" --threads "$t" \
    > "$out/torch_best_t$t.json"
done
load_after="$(cut -d' ' -f1-3 /proc/loadavg)"

"$python" - "$out" "$load_before" "$load_after" <<'PY'
import json, os, platform, subprocess, sys

out, load_before, load_after = sys.argv[1:4]
scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}

def load(*names):
    """Context of the first file and the median rows of all, by name."""
    ctx, rows = None, {}
    for name in names:
        with open(os.path.join(out, name)) as f:
            doc = json.load(f)
        ctx = doc.get("context", {}) if ctx is None else ctx
        for b in doc["benchmarks"]:
            if b.get("aggregate_name", "median") == "median":
                rows[b.get("run_name", b["name"])] = b
    return ctx, rows

def torch_files(kind):
    return sorted(n for n in os.listdir(out) if n.startswith(f"torch_{kind}_t") and n.endswith(".json"))

_, ours = load("mpirl.json")
pctx, pt_def = load(*torch_files("default"))
_, pt_best = load(*torch_files("best"))

def ms(row, field="real_time"):
    return row[field] * scale[row["time_unit"]]

cpu = "unknown"
for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
    if line.startswith("Model name:"):
        cpu = line.split(":", 1)[1].strip()
print(f"- CPU: {cpu}, {os.cpu_count()} cores; {platform.platform()}; {pctx.get('library', '?')}")
print(f"- load average (1, 5, 15 min) before: {load_before}; after: {load_after}")
print()
print("| benchmark | wall | CPU (main thread) | items per second (wall) |")
print("|---|---:|---:|---:|")
for name, row in ours.items():
    print(f"| `{name}` | {ms(row):.1f} ms | {ms(row, 'cpu_time'):.1f} ms | {row.get('items_per_second', 0):,.0f} |")
print()
print("| PPO update, 2048 x 10 epochs, minibatch 64 | mpirl wall / CPU | PyTorch as is wall / CPU |"
      " PyTorch best wall / CPU | PyTorch best / mpirl, wall | same, CPU |")
print("|---|---:|---:|---:|---:|---:|")
for name in pt_best:
    o, d, b = ours.get(name), pt_def.get(name), pt_best[name]
    if o is None:
        continue
    print(f"| `{name}` | {ms(o):.0f} / {ms(o, 'cpu_time'):.0f} ms | {ms(d):.0f} / {ms(d, 'cpu_time'):.0f} ms |"
          f" {ms(b):.0f} / {ms(b, 'cpu_time'):.0f} ms ({b['variant']}) | {ms(b) / ms(o):.2f}x |"
          f" {ms(b, 'cpu_time') / ms(o, 'cpu_time'):.2f}x |")
print()
print(f"(JSON files in {out})")
PY
