#!/usr/bin/env python3
"""The runner under MPI against the local runner, on loopback.

  mpi_sweep.py local <run_experiment> <mpiexec> <work dir> [flags...]
      the reference: the sweep run locally with --jobs 1 into <work dir>/local
  mpi_sweep.py same <run_experiment> <mpiexec> <work dir> [flags...]
      a sweep under `mpiexec -np 3` gives every run the files of the
      reference
  mpi_sweep.py kill <run_experiment> <mpiexec> <work dir> [flags...]
      rank 1 killed (SIGKILL) once some runs are done and others are not; the
      same command again skips the finished runs, redoes the rest and ends
      with the reference's files
  mpi_sweep.py unwritable <run_experiment> <mpiexec> <work dir> [flags...]
      an --out no rank can write to: the job stops (no rank left waiting)
      with an error naming the path

Compared per run: curve.csv without its wall-time column, summary.json
without its wall-time, speed and memory fields, and config.json.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

NP = 3
VOLATILE = {"wall_seconds", "env_steps_per_second", "peak_rss_mib_process"}


def mpi_prefix(mpiexec):
    cmd = [mpiexec, "-np", str(NP), "--oversubscribe"]
    if os.geteuid() == 0:
        cmd.append("--allow-run-as-root")
    return cmd


def mpi_env():
    env = dict(os.environ)
    # Containers often forbid the shared-memory transport's cross-process
    # copy; loopback needs neither it nor a network interface.
    env.setdefault("OMPI_MCA_btl_vader_single_copy_mechanism", "none")
    env.setdefault("OMPI_MCA_btl", "self,vader")
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    return env


def run(cmd, **kw):
    print("+", " ".join(cmd), flush=True)
    return subprocess.run(cmd, **kw)


def run_files(out):
    """{run folder: {file: comparable content}} of a sweep folder."""
    runs = {}
    for method in sorted(os.listdir(out)):
        mdir = os.path.join(out, method)
        if not os.path.isdir(mdir):
            continue
        for seed in sorted(os.listdir(mdir)):
            d = os.path.join(mdir, seed)
            if not os.path.isdir(d):
                continue
            files = {}
            curve = os.path.join(d, "curve.csv")
            if os.path.exists(curve):
                with open(curve) as f:
                    files["curve.csv"] = [line.rsplit(",", 1)[0] for line in f.read().splitlines()]
            summary = os.path.join(d, "summary.json")
            if os.path.exists(summary):
                with open(summary) as f:
                    files["summary.json"] = {k: v for k, v in json.load(f).items() if k not in VOLATILE}
            config = os.path.join(d, "config.json")
            if os.path.exists(config):
                with open(config) as f:
                    files["config.json"] = json.load(f)
            runs[method + "/" + seed] = files
    return runs


def same_files(local, spread):
    a, b = run_files(local), run_files(spread)
    if sorted(a) != sorted(b):
        sys.exit(f"different runs: {sorted(a)} against {sorted(b)}")
    for name in a:
        for f in ("curve.csv", "summary.json", "config.json"):
            if f not in a[name] or f not in b[name]:
                sys.exit(f"{name}: {f} missing ({local} or {spread})")
            if a[name][f] != b[name][f]:
                sys.exit(f"{name}/{f} differs:\n  local: {a[name][f]}\n  mpi:   {b[name][f]}")
    print(f"{len(a)} runs, the same files with --jobs 1 and on {NP} ranks")


def reference(work):
    out = os.path.join(work, "local")
    if not os.path.exists(os.path.join(out, "summary.md")):
        sys.exit(f"no reference sweep in {out} (the 'local' mode writes it)")
    return out


def summaries(out):
    return sum(1 for files in run_files(out).values() if "summary.json" in files) if os.path.isdir(out) else 0


def rank_pids(rank):
    """pids of this user's processes whose MPI rank is `rank`."""
    pids = []
    for p in os.listdir("/proc"):
        if not p.isdigit():
            continue
        try:
            with open(f"/proc/{p}/environ", "rb") as f:
                env = f.read().split(b"\0")
        except OSError:
            continue
        if f"OMPI_COMM_WORLD_RANK={rank}".encode() in env:
            pids.append(int(p))
    return pids


def main():
    mode, runner, mpiexec, work, *flags = sys.argv[1:]
    os.makedirs(work, exist_ok=True)
    spread = os.path.join(work, "mpi-" + mode)
    shutil.rmtree(spread, ignore_errors=True)
    mpi = [*mpi_prefix(mpiexec), runner, *flags, "--jobs", "1", "--out", spread]
    if mode == "local":
        out = os.path.join(work, "local")
        shutil.rmtree(out, ignore_errors=True)
        if run([runner, *flags, "--jobs", "1", "--out", out]).returncode != 0:
            sys.exit("the local sweep failed")
    elif mode == "same":
        local = reference(work)
        if run(mpi, env=mpi_env()).returncode != 0:
            sys.exit("the sweep under MPI failed")
        same_files(local, spread)
    elif mode == "kill":
        local = reference(work)
        total = len(run_files(local))
        job = subprocess.Popen(mpi, env=mpi_env())
        killed = None
        deadline = time.time() + 600
        # Kill rank 1 once some runs are done and others are not.
        while time.time() < deadline and job.poll() is None:
            done = summaries(spread)
            pids = rank_pids(1)
            if 0 < done < total - 1 and pids:
                for pid in pids:
                    os.kill(pid, signal.SIGKILL)
                killed = pids
                break
            time.sleep(0.05)
        code = job.wait(timeout=600)
        if killed is None:
            sys.exit("the sweep ended before a rank could be killed mid-sweep; give it more steps")
        done = summaries(spread)
        print(f"killed rank 1 (pid {killed}); the job ended with status {code}, {done} of {total} runs finished")
        if code == 0 or done == total:
            sys.exit("the job finished despite the kill; nothing was tested")
        res = run(mpi, env=mpi_env(), capture_output=True, text=True)
        print(res.stdout + res.stderr)
        if res.returncode != 0:
            sys.exit("the rerun under MPI failed")
        if f"({done} finished before)" not in res.stdout:
            sys.exit(f"the rerun did not skip the {done} runs finished before the kill")
        same_files(local, spread)
    elif mode == "unwritable":
        # A file where a folder should be: no rank, root included, can write there.
        blocker = os.path.join(work, "a-file")
        with open(blocker, "w") as f:
            f.write("not a folder\n")
        target = os.path.join(blocker, "out")
        cmd = [*mpi_prefix(mpiexec), runner, *flags, "--jobs", "1", "--out", target]
        res = run(cmd, env=mpi_env(), capture_output=True, text=True, timeout=120)
        text = res.stdout + res.stderr
        if res.returncode == 0 or target not in text:
            sys.exit(f"expected a failure naming {target}, got status {res.returncode}:\n{text}")
        print("the job stopped, naming the path")
    else:
        sys.exit("unknown mode " + mode)
    return 0


if __name__ == "__main__":
    sys.exit(main())
