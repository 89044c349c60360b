#!/usr/bin/env python3
# PyTorch counterpart of benchmarks/bench_nn_lstm.cpp: the same 2-layer LSTM
# (input 34, hidden 128) over 500-step sequences, forward and forward+backward
# with the loss on the top layer's last hidden state, on one thread.
#
# Prints Google Benchmark style JSON ({"benchmarks": [{"name", "real_time",
# "cpu_time", "time_unit"}]}) with the same benchmark names as the C++ program, so a run
# script can pair the two outputs by name; real_time (wall) and cpu_time are
# medians in milliseconds.
# Run with the Debian interpreter that has torch: /usr/bin/python3.
import argparse
import json
import statistics
import sys
import time

import torch

INPUT, HIDDEN, LAYERS, STEPS = 34, 128, 2, 500


def median_ms(fn, min_time, min_reps):
    """Median wall and CPU time of fn() in milliseconds, and the repetitions."""
    fn()  # warm-up: first calls allocate and pick kernels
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
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--min-time", type=float, default=2.0, help="seconds per case (default 2)")
    parser.add_argument("--min-reps", type=int, default=5, help="repetitions per case at least (default 5)")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 16])
    args = parser.parse_args()

    torch.set_num_threads(1)
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(INPUT, HIDDEN, num_layers=LAYERS)
    results = []
    for batch in args.batches:
        x = torch.randn(STEPS, batch, INPUT)
        w = torch.randn(batch, HIDDEN)  # fixed weights: loss = sum(w * h_last)

        def forward():
            with torch.no_grad():  # inference mode is PyTorch's fastest forward
                _, (h, _) = lstm(x)
                return h[-1]

        def forward_backward():
            lstm.zero_grad(set_to_none=False)
            _, (h, _) = lstm(x)
            loss = (h[-1] * w).sum()
            loss.backward()

        for name, fn in (("BM_LstmForward", forward), ("BM_LstmForwardBackward", forward_backward)):
            ms, cpu_ms, reps = median_ms(fn, args.min_time, args.min_reps)
            results.append({"name": f"{name}/batch:{batch}", "real_time": ms, "cpu_time": cpu_ms,
                            "time_unit": "ms", "iterations": reps, "aggregate_name": "median"})
            print(f"{name}/batch:{batch}: {ms:.3f} ms wall, {cpu_ms:.3f} ms CPU (median of {reps})",
                  file=sys.stderr)

    context = {"library": "torch " + torch.__version__, "threads": torch.get_num_threads(),
               "input": INPUT, "hidden": HIDDEN, "layers": LAYERS, "steps": STEPS}
    json.dump({"context": context, "benchmarks": results}, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
