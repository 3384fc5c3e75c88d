#!/usr/bin/python3
"""Studies over MPI, end to end: real `mpirun --oversubscribe -np 3 regolith ...` on loopback.

Checks, on a small simulated dataset, against the same command run as one process:
  1. a BOHB study: the same runs.jsonl (config, loss, metrics of every run) and incumbent;
  2. a worker rank killed mid-study (windows and bundles sent, not read), and one that hangs:
     the study completes, the lost run is requeued and recorded, the outcome is the same; runs
     past --run-timeout lose their workers, and with none left the study fails;
  3. mpirun stopped mid-study, then rerun: it resumes without redoing finished runs; rank 0
     killed: the workers give up and the job ends;
  4. train --cross-validate: the same cv.json;
  5. a grid (studies side by side over the ranks): each study as one process runs it.
"""
import argparse
import json
import os
import signal
import subprocess
import sys
import time

RANK_ENV = b"OMPI_COMM_WORLD_RANK="


def parse_args():
    p = argparse.ArgumentParser()
    p.add_argument("--cli", required=True)
    p.add_argument("--mpirun", required=True)
    p.add_argument("--work", required=True)
    p.add_argument("--grid", required=True, help="a small grid file (data/specs/paper-grid-small.yaml)")
    return p.parse_args()


def run(cmd, log, **kw):
    with open(log, "w") as out:
        return subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, timeout=300, **kw)


def runs_of(path):
    """Every run by (config id, budget), without what differs from run to run (wall times) or
    says where it ran (lost attempts)."""
    runs = {}
    with open(path) as f:
        for line in f:
            j = json.loads(line)
            for key in ("seconds", "lost_attempts", "job"):
                j.pop(key, None)
            j["metrics"].pop("train_seconds", None)
            runs[(j["config_id"], j["budget"])] = j
    return runs


def lines_of(path):
    with open(path) as f:
        return [json.loads(l) for l in f if l.strip()]


def same_study(reference, other, what):
    a, b = runs_of(os.path.join(reference, "runs.jsonl")), runs_of(os.path.join(other, "runs.jsonl"))
    if a != b:
        differ = [k for k in a.keys() | b.keys() if a.get(k) != b.get(k)]
        fail(f"{what}: runs.jsonl differs from one process's on {sorted(differ)[:5]}")
    sa = json.load(open(os.path.join(reference, "summary.json")))
    sb = json.load(open(os.path.join(other, "summary.json")))
    if sa["incumbent"]["config_id"] != sb["incumbent"]["config_id"]:
        fail(f"{what}: incumbent {sb['incumbent']['config_id']} != {sa['incumbent']['config_id']}")
    if not os.path.exists(os.path.join(other, "incumbent", "bundle.yaml")):
        fail(f"{what}: no incumbent bundle")
    print(f"ok: {what}: {len(b)} runs and incumbent {sb['incumbent']['config_id']} as one process's")


def fail(message):
    print("FAIL:", message)
    sys.exit(1)


def rank_pids(rank, marker):
    """PIDs of the regolith processes of MPI rank `rank` whose command line holds `marker`."""
    pids = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmdline = open(f"/proc/{pid}/cmdline", "rb").read()
            environ = open(f"/proc/{pid}/environ", "rb").read()
        except OSError:
            continue
        if marker.encode() in cmdline and RANK_ENV + str(rank).encode() + b"\0" in environ:
            pids.append(int(pid))
    return pids


def wait_for_runs(path, count, proc, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            fail(f"the job ended before {path} had {count} runs")
        if os.path.exists(path) and len(lines_of(path)) >= count:
            return
        time.sleep(0.1)
    fail(f"{path} never reached {count} runs")


def fault_mid_study(mpirun, tune, env, out, rank, fault, flags):
    """Runs the study in `out` over MPI and, after 3 runs, does `fault` to the one process of
    `rank`; the job must still finish."""
    proc = subprocess.Popen(mpirun + tune + ["--out", out, "--heartbeat-timeout", "5s"] + flags,
                            stdout=open(f"{out}.log", "w"), stderr=subprocess.STDOUT, env=env)
    wait_for_runs(f"{out}/runs.jsonl", 3, proc)
    victims = rank_pids(rank, out)
    if len(victims) != 1:
        fail(f"expected one process of rank {rank}, found {victims}")
    fault(victims[0])
    if proc.wait(timeout=300) != 0:
        fail(f"the study with a faulty rank {rank} exited {proc.returncode} ({out}.log)")


def main():
    a = parse_args()
    os.makedirs(a.work, exist_ok=True)
    os.chdir(a.work)
    subprocess.run(["rm", "-rf", "data", "one", "mpi", "killed", "hung", "stopped", "cv-one",
                    "cv-mpi", "grid-one", "grid-mpi", "orphans", "overrun"],
                   check=True)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    mpirun = [a.mpirun, "--oversubscribe", "--enable-recovery", "-np", "3"]
    r = run([a.cli, "simulate", "--out", "data", "--traverses", "2", "--waypoints", "3",
             "--width", "50", "--height", "50"], "simulate.log")
    if r.returncode != 0:
        fail("simulate failed")
    with open("space.yaml", "w") as f:
        f.write("parameters:\n"
                "  - {name: conv_layers, type: int, low: 1, high: 2}\n"
                "  - {name: filters_1, type: int, low: 4, high: 8}\n"
                "  - {name: filters_2, type: int, low: 4, high: 8, parent: conv_layers, at_least: 2}\n")
    tune = [a.cli, "tune", "--data", "data/logs", "--space", "space.yaml", "--min-budget", "1",
            "--max-budget", "9", "--eta", "3", "--iterations", "3", "--mc-samples", "4"]

    # 1. The same study as one process and over three ranks.
    if run(tune + ["--out", "one"], "one.log").returncode != 0:
        fail("the one-process study failed (one.log)")
    r = run(mpirun + tune + ["--out", "mpi", "--status-every", "0.2s"], "mpi.log", env=env)
    if r.returncode != 0:
        fail(f"mpirun study exited {r.returncode} (mpi.log)")
    same_study("one", "mpi", "-np 3")
    log = open("mpi.log").read()
    if "2 worker ranks evaluate" not in log or "rank 2" not in log:
        fail("mpi.log shows no worker ranks or no per-rank status lines")

    # 2. A worker killed mid-study; its run goes to the other worker.
    fault_mid_study(mpirun, tune, env, "killed", 1, lambda pid: os.kill(pid, signal.SIGKILL),
                    ["--mpi-data", "send", "--mpi-bundles", "send"])
    if "rank 1 (" not in open("killed.log").read() or "requeued" not in open("killed.log").read():
        fail("killed.log does not report rank 1 lost and its run requeued")
    lost = [r for r in lines_of("killed/runs.jsonl") if r.get("lost_attempts")]
    if not lost or lost[0]["lost_attempts"][0]["rank"] != 1:
        fail(f"runs.jsonl records no lost attempt on rank 1: {lost}")
    same_study("one", "killed", "a worker killed mid-study")
    print(f"ok: run {lost[0]['config_id']} lost on rank 1 was requeued and recorded")

    # 2b. A worker that hangs (stopped): given up on after the heartbeat timeout, its run
    # requeued; once it wakes it is told to exit, and the job ends normally.
    def hang(pid):
        os.kill(pid, signal.SIGSTOP)
        t0 = time.time()
        while "rank 2 (" not in open("hung.log").read() and time.time() - t0 < 60:
            time.sleep(0.2)
        os.kill(pid, signal.SIGCONT)

    fault_mid_study(mpirun, tune, env, "hung", 2, hang, [])
    if not any(r.get("lost_attempts") for r in lines_of("hung/runs.jsonl")):
        fail("runs.jsonl records no lost attempt for the hung worker")
    same_study("one", "hung", "a worker hung mid-study")

    # 2c. A run timeout shorter than any run: every worker overruns, is told to exit and is
    # lost; the study fails with UNAVAILABLE and writes no summary. (Under --enable-recovery
    # mpirun exits 0 whatever its ranks did, so the summary is what a script checks.)
    run(mpirun + tune + ["--out", "overrun", "--run-timeout", "0.01s"], "overrun.log", env=env)
    log = open("overrun.log").read()
    if ("ran past the 0.01-s run timeout" not in log or "UNAVAILABLE: every worker rank is lost"
            not in log or os.path.exists("overrun/summary.json")):
        fail("a study whose runs all overran did not fail with UNAVAILABLE (overrun.log)")
    print("ok: runs past --run-timeout lose their workers; with none left the study fails")

    # 3. mpirun stopped mid-study (as Ctrl-C or scancel would), then run again.
    proc = subprocess.Popen(mpirun + tune + ["--out", "stopped"], stdout=open("stopped.log", "w"),
                            stderr=subprocess.STDOUT, env=env)
    wait_for_runs("stopped/runs.jsonl", 4, proc)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    time.sleep(1)
    if rank_pids(0, "stopped") or rank_pids(1, "stopped") or rank_pids(2, "stopped"):
        fail("ranks outlived mpirun")
    before = len(lines_of("stopped/runs.jsonl"))
    total = len(runs_of("one/runs.jsonl"))
    if before >= total:
        fail(f"mpirun finished ({before} runs) before it was stopped; nothing to resume")
    r = run(mpirun + tune + ["--out", "stopped"], "resumed.log", env=env)
    if r.returncode != 0:
        fail(f"the resumed study exited {r.returncode} (resumed.log)")
    resumed = open("resumed.log").read()
    if f"{before} finished runs found" not in resumed:
        fail(f"resumed.log does not resume from the {before} finished runs")
    after = lines_of("stopped/runs.jsonl")
    if len(after) != total:
        fail(f"runs.jsonl holds {len(after)} runs after resuming, not {total}: runs were redone")
    same_study("one", "stopped", "stopped and resumed")
    print(f"ok: stopped after {before} of {total} runs, resumed without redoing them")

    # 3b. Rank 0 killed: nothing else would end the workers under --enable-recovery; they give
    # up once it is silent for the heartbeat timeout, and the job ends.
    proc = subprocess.Popen(mpirun + tune + ["--out", "orphans", "--heartbeat-timeout", "5s"],
                            stdout=open("orphans.log", "w"), stderr=subprocess.STDOUT, env=env)
    wait_for_runs("orphans/runs.jsonl", 3, proc)
    for pid in rank_pids(0, "orphans"):
        os.kill(pid, signal.SIGKILL)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        fail("the workers outlived rank 0 by a minute (orphans.log)")
    if open("orphans.log").read().count("this worker gives up") != 2:
        fail("orphans.log does not show both workers giving up")
    print("ok: with rank 0 killed, both workers gave up and the job ended")

    # 4. Cross-validation folds over the ranks.
    # 5-s blocks: with 20-s ones this small site's few sand blocks can all miss a fold's training
    # part, and a fold cannot train on one class.
    cv = [a.cli, "train", "--data", "data/logs", "--folds", "3", "--cross-validate", "--epochs",
          "3", "--mc-samples", "4", "--block-seconds", "5"]
    if run(cv + ["--out", "cv-one", "--json", "cv-one.json"], "cv-one.log").returncode != 0:
        fail("one-process cross-validation failed (cv-one.log)")
    r = run(mpirun + cv + ["--out", "cv-mpi", "--json", "cv-mpi.json"], "cv-mpi.log", env=env)
    if r.returncode != 0:
        fail(f"mpirun cross-validation exited {r.returncode} (cv-mpi.log)")
    if json.load(open("cv-one.json")) != json.load(open("cv-mpi.json")):
        fail("cv.json over MPI differs from one process's")
    for k in range(3):
        if not os.path.exists(f"cv-mpi/fold-{k}/bundle.yaml"):
            fail(f"no bundle for fold {k}")
    print("ok: cross-validation over 3 ranks gives one process's cv.json and fold bundles")

    # 5. A grid: its studies run side by side on the workers.
    grid = [a.cli, "tune", "--grid", a.grid, "--data", "data/logs", "--space", "space.yaml",
            "--min-budget", "1", "--max-budget", "3", "--eta", "3", "--iterations", "2",
            "--mc-samples", "4"]
    if run(grid + ["--out", "grid-one"], "grid-one.log").returncode != 0:
        fail("the one-process grid failed (grid-one.log)")
    r = run(mpirun + grid + ["--out", "grid-mpi", "--mpi-data", "send"], "grid-mpi.log", env=env)
    if r.returncode != 0:
        fail(f"mpirun grid exited {r.returncode} (grid-mpi.log)")
    studies = sorted(d for d in os.listdir("grid-one") if os.path.isdir(os.path.join("grid-one", d)))
    if len(studies) != 2:
        fail(f"the small grid should hold 2 studies, not {studies}")
    for study in studies:
        same_study(os.path.join("grid-one", study), os.path.join("grid-mpi", study), f"grid {study}")
    if not os.path.exists("grid-mpi/report.html"):
        fail("no grid report over MPI")
    log = open("grid-mpi.log").read()
    if not all(f"[{study}] " in log for study in studies):
        fail("grid-mpi.log does not prefix each study's lines with its name")


if __name__ == "__main__":
    main()
