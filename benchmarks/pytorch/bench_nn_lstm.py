#!/usr/bin/env python3
# PyTorch counterpart of benchmarks/bench_nn_lstm.cpp: torch.nn.LSTM(34, 128,
# num_layers=2) over 500-step sequences at batch 1 and 16, forward and
# forward+backward with the loss sum(w * h_last) on the top layer's last
# hidden state (the C++ program's work), on one thread.
#
# PyTorch gets its best shot: each case runs in every variant that does the
# same arithmetic (forward under no_grad and inference_mode; gradients
# zeroed in place or set to None) and the fastest median is reported, with
# the variant. Prints Google Benchmark style JSON ({"benchmarks": [{"name",
# "real_time", "cpu_time", "time_unit"}]}) with the C++ program's benchmark
# names, so a run script can pair the two outputs by name; real_time (wall)
# and cpu_time are medians of repeated timings.
# Run with the Debian interpreter that has torch: /usr/bin/python3.
import argparse
import json
import statistics
import sys
import time

import torch

INPUT, HIDDEN, LAYERS, STEPS = 34, 128, 2, 500


def median_ms(fn, min_time, min_reps):
    """Median wall and CPU milliseconds of fn(), and the repetitions."""
    for _ in range(3):  # warm-up: first calls allocate and pick kernels
        fn()
    wall, cpu = [], []
    start = time.perf_counter()
    while len(wall) < min_reps or time.perf_counter() - start < min_time:
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    return statistics.median(wall), statistics.median(cpu), len(wall)


def main():
    parser = argparse.ArgumentParser(description="PyTorch side of bench_nn_lstm")
    parser.add_argument("--min-time", type=float, default=2.0, help="seconds per variant (default 2)")
    parser.add_argument("--min-reps", type=int, default=5, help="repetitions per variant at least (default 5)")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 16])
    args = parser.parse_args()

    torch.set_num_threads(1)
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(INPUT, HIDDEN, num_layers=LAYERS)
    results = []

    def record(name, variants):
        best = None
        for label, fn in variants:
            ms, cpu_ms, reps = median_ms(fn, args.min_time, args.min_reps)
            print(f"{name} [{label}]: {ms:.2f} ms wall, {cpu_ms:.2f} ms CPU (median of {reps})", file=sys.stderr)
            if best is None or ms < best[0]:
                best = (ms, cpu_ms, reps, label)
        results.append({"name": name, "real_time": best[0], "cpu_time": best[1], "time_unit": "ms",
                        "iterations": best[2], "aggregate_name": "median", "variant": best[3]})

    for batch in args.batches:
        x = torch.randn(STEPS, batch, INPUT)  # time-major, as nn.LSTM expects
        w = torch.randn(batch, HIDDEN)

        def fwd_no_grad(x=x):
            with torch.no_grad():
                return lstm(x)[1][0][-1]

        def fwd_inference(x=x):
            with torch.inference_mode():
                return lstm(x)[1][0][-1]

        record(f"BM_LstmForward/batch:{batch}", [("no_grad", fwd_no_grad), ("inference_mode", fwd_inference)])

        variants = []
        for set_to_none in (False, True):
            def fwd_bwd(x=x, w=w, set_to_none=set_to_none):
                lstm.zero_grad(set_to_none=set_to_none)
                _, (h, _) = lstm(x)
                (h[-1] * w).sum().backward()

            variants.append((f"zero_grad set_to_none={set_to_none}", fwd_bwd))
        record(f"BM_LstmForwardBackward/batch:{batch}", variants)

    context = {"library": "torch " + torch.__version__, "threads": torch.get_num_threads(),
               "input": INPUT, "hidden": HIDDEN, "layers": LAYERS, "steps": STEPS}
    json.dump({"context": context, "benchmarks": results}, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
