#!/usr/bin/env python3
"""End-to-end speed of the paper's direct-sine run (population 100, 200 generations, 10 s at
dt 0.002) with 1 and 2 threads, beside the bare-ODE floor for the same number of steps measured
by bench_sim in the same session. Also peak memory and journal bytes per individual.

    python3 bench/evolve_speed.py [--orni build/apps/orni] [--bench build/bench/bench_sim]
"""
import argparse
import json
import os
import shutil
import sqlite3
import subprocess
import tempfile
import time


def bare_step_us(bench):
    out = subprocess.run([bench, "--benchmark_filter=BM_BareStep/direct$",
                          "--benchmark_repetitions=5", "--benchmark_report_aggregates_only=true",
                          "--benchmark_format=json"], check=True, capture_output=True, text=True)
    for b in json.loads(out.stdout)["benchmarks"]:
        if b.get("aggregate_name") == "median":
            return b["s_per_step"] * 1e6
    raise SystemExit("no median in bench output")


def run(orni, threads, args):
    d = tempfile.mkdtemp(prefix="orni_speed_")
    cmd = [orni, "evolve", "--preset", "direct-sine", "--threads", str(threads),
           "--out", d] + args
    t0 = time.time()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.time() - t0
    if status != 0:
        raise SystemExit(f"{cmd} failed: {status}")
    db = os.path.join(d, "run.db")
    con = sqlite3.connect(db)
    rows = con.execute("select count(*) from individuals").fetchone()[0]
    evals = con.execute("select count(*) from individuals where inherited = 0").fetchone()[0]
    con.close()
    size = os.path.getsize(db)
    shutil.rmtree(d)
    return {"wall": wall, "rss_mb": usage.ru_maxrss / 1024, "rows": rows, "evals": evals,
            "db_bytes": size}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--orni", default="build/apps/orni")
    ap.add_argument("--bench", default="build/bench/bench_sim")
    ap.add_argument("--generations", default=None)
    a = ap.parse_args()
    extra = ["--generations", a.generations] if a.generations else []
    floor_us = bare_step_us(a.bench)
    r = {t: run(a.orni, t, extra) for t in (1, 2)}
    steps = r[1]["evals"] * 5000
    print(f"bare ODE step (direct model): {floor_us:.3f} us; {r[1]['evals']} evaluations, "
          f"{steps} steps")
    print("| threads | wall (s) | floor (s) | wall / floor | evaluations/s | peak RSS (MB) |")
    print("|---|---|---|---|---|---|")
    for t in (1, 2):
        floor = steps * floor_us * 1e-6 / t
        print(f"| {t} | {r[t]['wall']:.1f} | {floor:.1f} | {r[t]['wall'] / floor:.3f} | "
              f"{r[t]['evals'] / r[t]['wall']:.1f} | {r[t]['rss_mb']:.1f} |")
    print(f"\n2-thread speed-up: {r[1]['wall'] / r[2]['wall']:.3f}x")
    print(f"journal: {r[2]['db_bytes']} bytes for {r[2]['rows']} rows "
          f"({r[2]['db_bytes'] / r[2]['rows']:.0f} bytes per individual row)")


if __name__ == "__main__":
    main()
