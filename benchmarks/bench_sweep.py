"""Sweeps on Dask: throughput on 1 and 2 workers, the sweep machinery's per-run overhead, and
1000 runs without a lost row, also with a worker killed midway.

Rerun with::

    python benchmarks/bench_sweep.py throughput          # 200 runs of seed 004 sim 1 (1 s), 1 and 2 workers
    python benchmarks/bench_sweep.py throughput --runs 200 --reps 2
    python benchmarks/bench_sweep.py soak                # 1000 runs, then 1000 with a worker SIGKILLed midway

``throughput``, side by side in this process, repetitions alternating:

* *alone*: the same runs one after another in this process by :func:`cosim.study.parallel.execute`
  (the worker's function: scenario kept, FMUs extracted once, ``Result`` made) -- the runs'
  own time, with nothing of the sweep machinery around them;
* *sweep, K workers*: :func:`cosim.study.sweep.run_sweep` of the same plan (rows made, kept on
  disk as they arrive, the table written at the end) on a local Dask cluster of K worker
  processes started beforehand and warmed by a few runs of the same scenario (cluster start
  is reported separately: it is paid once per sweep, not per run).

Reported: runs per second; the speed-up of 2 workers over 1; the per-run overhead of the
sweep on one worker, ``(sweep wall time / runs) / (alone wall time / runs) - 1`` (dispatch,
result transfer, rows, files; the FMUs' reuse is in both), and the same ratio of CPU time
(the workers', plus this process's: client and scheduler), which other jobs on the machine
disturb less than wall time. Goals (issue 12): speed-up >= 1.8, overhead <= 10 %. The load
is printed with the numbers: two cores shared by other jobs make both worse; so is the number
of cores each variant obtained (its CPU seconds over its wall seconds), which bounds the
speed-up 2 workers can show on a busy machine.

``soak``: 1000 runs of seed 004 sim 1 (0.3 s) on 2 workers; then the same sweep again
while a thread SIGKILLs one worker process once half the rows are on disk. Checked: 1000
rows, every one completed, the same keys and the same metrics in both sweeps.
"""
from __future__ import annotations

import argparse
import logging
import os
import signal
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

from cosim.study.parallel import configure_dask, execute
from cosim.study.runner import prepare_fmus
from cosim.study.scenario import load_scenario
from cosim.study.sweep import SweepSpec, parse_grid, plan_sweep, run_sweep


def _plan(runs: int, stop_time: float):
    scenario = load_scenario("seed004_scara", cases=["sim1"], stop_time=stop_time)
    spec = SweepSpec(cases=("sim1",), grid=(parse_grid(f"ctl.Kp=linspace(150, 250, {runs})"),), name="bench")
    plan = plan_sweep(scenario, spec)
    prepare_fmus([scenario.cases["sim1"].system], None)
    return plan


def _cluster(workers: int):
    from dask.distributed import Client, LocalCluster

    configure_dask()  # as cosim.study.parallel sets up its own clusters
    started = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=50)
    client = Client(cluster)
    return cluster, client, time.perf_counter() - started


def _alone(plan) -> tuple[float, float]:
    """Wall and CPU seconds of the runs one after another in this process."""
    tasks = plan.tasks()
    execute(tasks[0])  # this process's first run loads the scenario, extracts the FMUs
    started, cpu = time.perf_counter(), time.process_time()
    for task in tasks:
        outcome = execute(task)
        assert outcome.status == "completed", outcome.error
    return time.perf_counter() - started, time.process_time() - cpu


def _swept(plan, client, out: Path, warm) -> tuple[float, float]:
    """Wall seconds of the sweep, and CPU seconds of its workers, this process (client and
    scheduler) together."""
    address = client.scheduler.address
    run_sweep(warm, out=out / "warm", scheduler=address)  # each worker: imports, scenario, FMUs
    workers = client.run(time.process_time)
    started, cpu = time.perf_counter(), time.process_time()
    frame = run_sweep(plan, out=out / "sweep", scheduler=address)
    elapsed, cpu = time.perf_counter() - started, time.process_time() - cpu
    worker_cpu = sum(client.run(time.process_time)[w] - t for w, t in workers.items())
    print(f"    {len(plan.runs)} runs: workers' CPU {worker_cpu / len(plan.runs) * 1e3:.1f} ms/run, "
          f"this process (client, scheduler) {cpu / len(plan.runs) * 1e3:.1f} ms/run", flush=True)
    cpu += worker_cpu
    assert (frame["status"] == "completed").all(), frame["error"].dropna().head()
    return elapsed, cpu


def throughput(runs: int, reps: int, stop_time: float) -> None:
    plan = _plan(runs, stop_time)
    warm = _plan(8, stop_time)
    clusters = {k: _cluster(k) for k in (1, 2)}
    for k, (_, _, start) in clusters.items():
        print(f"cluster of {k} worker(s) started in {start:.2f} s")
    times: dict[str, list[float]] = {"alone": [], "1 worker": [], "2 workers": []}
    cpus: dict[str, list[float]] = {k: [] for k in times}
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(reps):
            wall, cpu = _alone(plan)
            times["alone"].append(wall)
            cpus["alone"].append(cpu)
            for k, label in ((1, "1 worker"), (2, "2 workers")):
                cluster, client, _ = clusters[k]
                wall, cpu = _swept(plan, client, Path(tmp) / f"{k}-{rep}", warm)
                times[label].append(wall)
                cpus[label].append(cpu)
            loads.append(os.getloadavg()[0])
            print(f"  rep {rep + 1}: " + ", ".join(f"{k} {v[-1]:.2f} s ({cpus[k][-1] / v[-1]:.2f} cores)"
                                                   for k, v in times.items())
                  + f"; speed-up {times['1 worker'][-1] / times['2 workers'][-1]:.2f}  (load {loads[-1]:.2f})",
                  flush=True)
    for cluster, client, _ in clusters.values():
        client.close()
        cluster.close()
    best = {k: min(v) for k, v in times.items()}  # wall and CPU each the best of its repetitions
    cpu = {k: min(v) for k, v in cpus.items()}
    print(f"{runs} runs of seed004_scara sim1, {stop_time:g} s each ({int(stop_time / 0.001)} steps); best of "
          f"{reps}; 1-minute load {min(loads):.2f}-{max(loads):.2f} (2 cores)")
    for label, value in best.items():
        print(f"  {label:<10}: {value:7.2f} s  {runs / value:6.2f} runs/s  {value / runs * 1e3:6.1f} ms/run wall, "
              f"{cpu[label] / runs * 1e3:6.1f} ms/run CPU (all processes)")
    print(f"  speed-up, 2 workers over 1: {best['1 worker'] / best['2 workers']:.2f}  (goal >= 1.8)")
    print(f"  per-run overhead of the sweep on 1 worker: {best['1 worker'] / best['alone'] - 1:+.1%} wall, "
          f"{cpu['1 worker'] / cpu['alone'] - 1:+.1%} CPU  (goal <= 10 %)")
    print(f"  medians: " + ", ".join(f"{k} {statistics.median(v):.2f} s" for k, v in times.items()))


def soak(runs: int, stop_time: float) -> None:
    plan = _plan(runs, stop_time)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label in ("undisturbed", "a worker SIGKILLed"):
            cluster, client, _ = _cluster(2)
            out = Path(tmp) / label.replace(" ", "_")
            killed: list[int] = []
            if label != "undisturbed":
                pids = list(client.run(os.getpid).values())
                journal = out.parent / f".{out.name}.rows" / "rows"

                def kill() -> None:
                    while not journal.is_dir() or len(os.listdir(journal)) < runs // 2:
                        time.sleep(0.05)
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])

                threading.Thread(target=kill, daemon=True).start()
            started = time.perf_counter()
            frame = run_sweep(plan, out=out, scheduler=cluster.scheduler_address)
            elapsed = time.perf_counter() - started
            after = sorted(client.run(os.getpid).values())  # the nanny restarts a killed worker: a new pid
            client.close()
            cluster.close()
            counts = frame["status"].value_counts().to_dict()
            print(f"{label}: {len(frame)} rows in {elapsed:.1f} s, {counts}"
                  + (f", killed pid {killed[0]} at {runs // 2} rows on disk; worker pids after: {after}"
                     if killed else ""), flush=True)
            assert len(frame) == runs and counts == {"completed": runs}, counts
            assert not killed if label == "undisturbed" else killed
            results[label] = frame.set_index("key")
    metrics = [c for c in results["undisturbed"].columns if c.startswith("joint ")]
    first, second = results["undisturbed"][metrics], results["a worker SIGKILLed"].loc[results["undisturbed"].index][metrics]
    assert first.equals(second), "the runs redone after the kill differ"
    print(f"0 lost rows in either sweep; the {len(metrics)} metric columns of all {runs} rows are equal between them")


def main(argv: list[str] | None = None) -> int:
    logging.getLogger("distributed").setLevel(logging.ERROR)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("what", choices=("throughput", "soak"))
    parser.add_argument("--runs", type=int)
    parser.add_argument("--reps", type=int, default=2)
    parser.add_argument("--stop-time", type=float)
    args = parser.parse_args(argv)
    if args.what == "throughput":
        throughput(args.runs or 200, args.reps, args.stop_time or 1.0)
    else:
        soak(args.runs or 1000, args.stop_time or 0.3)
    return 0


if __name__ == "__main__":
    sys.exit(main())
