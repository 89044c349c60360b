#!/usr/bin/env python3
# PyTorch counterpart of benchmarks/bench_nn_mlp.cpp: the MLP 30 -> 256 -> 256 -> 4
# (ReLU, and tanh) train step (zero_grad + forward + MSE loss + backward +
# Adam) at several batch sizes, and forward alone at batch 1, on one thread.
#
# PyTorch gets its best shot: each case runs in every variant that does the
# same arithmetic (Adam with foreach on and off; forward under no_grad and
# inference_mode) and the fastest median is reported, with the variant.
# Prints Google Benchmark style JSON ({"benchmarks": [{"name", "real_time",
# "cpu_time", "time_unit"}]}) with the C++ program's benchmark names, so a
# run script can pair the two outputs by name. Each call is timed alone;
# real_time is the median wall time, cpu_time the median process CPU time
# (the fairer number when other programs share the cores).
# Run with the Debian interpreter that has torch: /usr/bin/python3.
import argparse
import json
import os
import statistics
import sys
import time

# One thread means one for OpenBLAS too: torch.set_num_threads(1) does not
# reach OpenBLAS's own pool, which otherwise splits large products over
# every core. Both are read when the libraries load, so set them first.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

IN, HIDDEN, OUT = 30, 256, 4


def median_us(fn, min_time, min_reps):
    for _ in range(20):  # warm-up: first calls allocate and pick kernels
        fn()
    wall, cpu = [], []
    start = time.perf_counter()
    while len(wall) < min_reps or time.perf_counter() - start < min_time:
        c0 = time.process_time_ns()
        t0 = time.perf_counter_ns()
        fn()
        wall.append((time.perf_counter_ns() - t0) / 1e3)
        cpu.append((time.process_time_ns() - c0) / 1e3)
    return statistics.median(wall), statistics.median(cpu), len(wall)


def make_mlp(act):
    return torch.nn.Sequential(torch.nn.Linear(IN, HIDDEN), act(), torch.nn.Linear(HIDDEN, HIDDEN), act(),
                               torch.nn.Linear(HIDDEN, OUT))


def main():
    parser = argparse.ArgumentParser(description="PyTorch side of bench_nn_mlp")
    parser.add_argument("--min-time", type=float, default=1.0, help="seconds per variant (default 1)")
    parser.add_argument("--min-reps", type=int, default=20, help="repetitions per variant at least (default 20)")
    parser.add_argument("--batches", type=int, nargs="+", default=[64, 128, 2048], help="train-step batch sizes")
    parser.add_argument("--forward-batches", type=int, nargs="+", default=[1, 128], help="forward batch sizes")
    args = parser.parse_args()

    torch.set_num_threads(1)
    torch.manual_seed(0)
    results = []

    def record(name, variants):
        best = None
        for label, fn in variants:
            wall, cpu, reps = median_us(fn, args.min_time, args.min_reps)
            print(f"{name} [{label}]: {wall:.1f} us wall, {cpu:.1f} us cpu (median of {reps})", file=sys.stderr)
            if best is None or wall < best[0]:
                best = (wall, cpu, reps, label)
        results.append({"name": name, "real_time": best[0], "cpu_time": best[1], "time_unit": "us",
                        "iterations": best[2], "aggregate_name": "median", "variant": best[3]})

    for bench, act in (("BM_MlpTrainStep", torch.nn.ReLU), ("BM_MlpTrainStepTanh", torch.nn.Tanh)):
        for batch in args.batches:
            x = torch.randn(batch, IN)
            target = torch.randn(batch, OUT)
            variants = []
            for foreach in (False, True):
                net = make_mlp(act)
                opt = torch.optim.Adam(net.parameters(), lr=1e-4, foreach=foreach)

                def step(net=net, opt=opt):
                    opt.zero_grad(set_to_none=True)
                    loss = torch.nn.functional.mse_loss(net(x), target)
                    loss.backward()
                    opt.step()

                variants.append((f"adam foreach={foreach}", step))
            record(f"{bench}/batch:{batch}", variants)

    for bench, act in (("BM_MlpForward", torch.nn.ReLU), ("BM_MlpForwardTanh", torch.nn.Tanh)):
        net = make_mlp(act)
        for batch in args.forward_batches:
            x = torch.randn(batch, IN)

            def fwd_no_grad(net=net, x=x):
                with torch.no_grad():
                    return net(x)

            def fwd_inference(net=net, x=x):
                with torch.inference_mode():
                    return net(x)

            record(f"{bench}/batch:{batch}", [("no_grad", fwd_no_grad), ("inference_mode", fwd_inference)])

    context = {"library": "torch " + torch.__version__, "threads": torch.get_num_threads(),
               "process_threads": len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else None,
               "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE", ""),
               "widths": [IN, HIDDEN, HIDDEN, OUT]}
    json.dump({"context": context, "benchmarks": results}, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
