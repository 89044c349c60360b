#!/usr/bin/env bash
# Runs the MLP benchmarks of mpirl (benchmarks/bench_nn_mlp.cpp) and of
# PyTorch (benchmarks/pytorch/bench_nn_mlp.py, one thread) back to back, then
# the LSTM pair (bench_nn_lstm.cpp, pytorch/bench_nn_lstm.py) when
# bench_nn_lstm is built, and prints one Markdown report: machine, both
# sides side by side, ratios and the targets of docs/benchmarks.md.
#
# Usage: benchmarks/run_nn_vs_pytorch.sh [BUILD_DIR [BLAS_BUILD_DIR]]
#   BUILD_DIR       build of the `release` preset (-O3) with bench_nn_mlp
#                   built; default build/release
#   BLAS_BUILD_DIR  optional build with -DMPIRL_USE_BLAS=ON (preset
#                   release-blas), run as a third column
# Environment: PYTHON (interpreter with torch; default /usr/bin/python3),
#   REPS (Google Benchmark repetitions, default 5), PT_MIN_TIME (seconds per
#   PyTorch variant, default 1), OUT_DIR (keep the JSON files there).
#
# PyTorch runs twice: in the environment as it is, and at its best, with
# OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE unset (they pin OpenBLAS to slower
# kernels) and glibc's allocator told to keep memory (it otherwise returns
# and refetches PyTorch's buffers every step). Only these commands change
# the environment. Every side runs on one thread (OPENBLAS_NUM_THREADS=1).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
build="${1:-$root/build/release}"
blas_build="${2:-}"
python="${PYTHON:-/usr/bin/python3}"
reps="${REPS:-5}"
pt_min_time="${PT_MIN_TIME:-1}"
out="${OUT_DIR:-$(mktemp -d)}"
mkdir -p "$out"

bench="$build/benchmarks/bench_nn_mlp"
if [[ ! -x "$bench" ]]; then
  echo "error: $bench not found; build it first, e.g." >&2
  echo "  cmake --preset release && cmake --build build/release --target bench_nn_mlp" >&2
  exit 1
fi

best_env=(env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE
          MALLOC_MMAP_THRESHOLD_=4294967296 MALLOC_TRIM_THRESHOLD_=17179869184 MALLOC_TOP_PAD_=268435456
          OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1)
gb_args=(--benchmark_repetitions="$reps" --benchmark_report_aggregates_only=true --benchmark_format=json)

load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
echo "running mpirl ($bench) ..." >&2
"${best_env[@]}" "$bench" "${gb_args[@]}" > "$out/mpirl.json"
if [[ -n "$blas_build" ]]; then
  echo "running mpirl with MPIRL_USE_BLAS ($blas_build) ..." >&2
  "${best_env[@]}" "$blas_build/benchmarks/bench_nn_mlp" "${gb_args[@]}" > "$out/mpirl_blas.json"
fi
echo "running PyTorch, environment as it is ..." >&2
OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 "$python" "$here/pytorch/bench_nn_mlp.py" --min-time "$pt_min_time" \
  > "$out/torch_default.json"
echo "running PyTorch at its best ..." >&2
"${best_env[@]}" "$python" "$here/pytorch/bench_nn_mlp.py" --min-time "$pt_min_time" > "$out/torch_best.json"
if [[ -x "$build/benchmarks/bench_nn_lstm" ]]; then
  echo "running the LSTM pair (mpirl, PyTorch as it is, PyTorch at its best) ..." >&2
  "${best_env[@]}" "$build/benchmarks/bench_nn_lstm" "${gb_args[@]}" > "$out/lstm_mpirl.json"
  OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 "$python" "$here/pytorch/bench_nn_lstm.py" --min-time "$pt_min_time" \
    > "$out/lstm_torch_default.json"
  "${best_env[@]}" "$python" "$here/pytorch/bench_nn_lstm.py" --min-time "$pt_min_time" > "$out/lstm_torch_best.json"
fi
load_after="$(cut -d' ' -f1-3 /proc/loadavg)"

"$python" - "$out" "$load_before" "$load_after" <<'PY'
import json, os, platform, re, subprocess, sys

out, load_before, load_after = sys.argv[1:4]
scale = {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}

def load(name):
    path = os.path.join(out, name)
    if not os.path.exists(path):
        return None, {}
    with open(path) as f:
        doc = json.load(f)
    rows = {}
    for b in doc["benchmarks"]:
        if b.get("aggregate_name", "median") != "median":
            continue
        key = re.sub(r"/min_time:[0-9.]+", "", b.get("run_name", b["name"]))
        rows[key] = b
    return doc.get("context", {}), rows

ctx, ours = load("mpirl.json")
_, blas = load("mpirl_blas.json")
pctx, pt_def = load("torch_default.json")
_, pt_best = load("torch_best.json")

def us(row, field="real_time"):
    """Microseconds; for real_time, the per-iteration median (counter
    wall_median_us) when the program reports one, like the PyTorch side."""
    if not row:
        return float("nan")
    if field == "real_time" and "wall_median_us" in row:
        return row["wall_median_us"]
    return row[field] * scale[row["time_unit"]]

cpu = "unknown"
try:
    for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
        if line.startswith("Model name:"):
            cpu = line.split(":", 1)[1].strip()
except OSError:
    pass

print("## Run")
print()
print(f"- CPU: {cpu}, {os.cpu_count()} cores; {platform.platform()}")
print(f"- mpirl: products by {ctx.get('mpirl_products', '?')}, kernels {ctx.get('mpirl_sgemm_kernels', '?')}")
print(f"- PyTorch: {pctx.get('library', '?')}, {pctx.get('threads', '?')} thread(s),"
      f" {pctx.get('process_threads', '?')} process thread(s)")
print(f"- load average (1, 5, 15 min) before: {load_before}; after: {load_after}")
print()

def sgemm_rate(rows, name):
    r = rows.get(name)
    return r.get("GFLOPS", float("nan")) if r else float("nan")

print("## SGEMM 1024^3, one core")
print()
print("| product | GFLOP/s |")
print("|---|---:|")
print(f"| mpirl kernels (`BM_Sgemm1024`) | {sgemm_rate(ours, 'BM_Sgemm1024'):.1f} |")
print(f"| Eigen's own kernel (`BM_SgemmEigen1024`) | {sgemm_rate(ours, 'BM_SgemmEigen1024'):.1f} |")
if blas:
    print(f"| OpenBLAS through Eigen (`MPIRL_USE_BLAS`) | {sgemm_rate(blas, 'BM_Sgemm1024'):.1f} |")
print()

names = [n for n in pt_best if n in ours]
print("## MLP 30-256-256-4, one thread: median times in microseconds")
print()
head = "| case | mpirl | "
head += "mpirl+BLAS | " if blas else ""
head += "PyTorch (env as is) | PyTorch (best env) | PyTorch best / mpirl | same, CPU time |"
print(head)
print("|---|---:|" + ("---:|" if blas else "") + "---:|---:|---:|---:|")
ratios = {}
for n in names:
    o, d, b = ours[n], pt_def.get(n), pt_best[n]
    best_wall = min(us(d), us(b)) if d else us(b)
    best_cpu = min(us(d, "cpu_time"), us(b, "cpu_time")) if d else us(b, "cpu_time")
    ratio, ratio_cpu = best_wall / us(o), best_cpu / us(o, "cpu_time")
    ratios[n] = (ratio, ratio_cpu)
    cells = [n, f"{us(o):.1f}"]
    if blas:
        cells.append(f"{us(blas.get(n)):.1f}")
    cells += [f"{us(d):.1f}" if d else "-", f"{us(b):.1f}", f"{ratio:.2f}x", f"{ratio_cpu:.2f}x"]
    print("| " + " | ".join(cells) + " |")
print()

_, lstm = load("lstm_mpirl.json")
_, lstm_def = load("lstm_torch_default.json")
_, lstm_best = load("lstm_torch_best.json")
if lstm:
    print("## LSTM 2 layers, input 34, hidden 128, 500 steps, one thread: median times in milliseconds")
    print()
    print("| case | mpirl | PyTorch (env as is) | PyTorch (best env) | PyTorch best / mpirl | same, CPU time |")
    print("|---|---:|---:|---:|---:|---:|")
    for n in [n for n in lstm_best if n in lstm]:
        o, d, b = lstm[n], lstm_def.get(n), lstm_best[n]
        best_wall = min(us(d), us(b)) if d else us(b)
        best_cpu = min(us(d, "cpu_time"), us(b, "cpu_time")) if d else us(b, "cpu_time")
        ratios[n] = (best_wall / us(o), best_cpu / us(o, "cpu_time"))
        print(f"| {n} | {us(o) / 1e3:.2f} | {us(d) / 1e3:.1f} | {us(b) / 1e3:.1f} | {ratios[n][0]:.1f}x |"
              f" {ratios[n][1]:.1f}x |")
    print()

# The machine's SGEMM rate: the best single-core 1024^3 rate measured in
# these binaries (mpirl's kernels, Eigen's, and OpenBLAS's when a BLAS build
# was given), so the MLP is judged against the fastest product available.
rates = {"mpirl kernels": sgemm_rate(ours, "BM_Sgemm1024"), "Eigen": sgemm_rate(ours, "BM_SgemmEigen1024")}
if blas:
    rates["OpenBLAS"] = sgemm_rate(blas, "BM_Sgemm1024")
rates = {k: v for k, v in rates.items() if v == v}
sg_name = max(rates, key=rates.get)
sg = rates[sg_name]
print("## Targets")
print()
print("| target | measured | met |")
print("|---|---:|:---:|")
def verdict(ok):
    return "yes" if ok else "**no**"
for n, need in (("BM_MlpTrainStep/batch:128", 2.5), ("BM_MlpForward/batch:1", 8.0),
                ("BM_LstmForwardBackward/batch:1", 10.0)):
    if n in ratios:
        r, rc = ratios[n]
        print(f"| {n} at least {need}x faster than PyTorch at its best | {r:.2f}x (CPU time {rc:.2f}x) |"
              f" {verdict(r >= need)} |")
n = "BM_MlpTrainStep/batch:128"
if n in ours:
    g = ours[n].get("GFLOPS", float("nan"))
    print(f"| {n} above 65% of the SGEMM rate | {g:.1f} of {sg:.1f} GFLOP/s ({sg_name}) = {100 * g / sg:.0f}% |"
          f" {verdict(g >= 0.65 * sg)} |")
print()
print(f"(JSON files in {out})")
PY
