#!/usr/bin/env python3
"""Threads against MPI workers on this machine, rank 0's own cost, and a projection to a cluster.

    python3 bench/mpi_scaling.py [--orni build/apps/orni] [--generations 30] [--repeats 2]
                                 [--skip-throughput] [--skip-batches] [--skip-overhead]

1. Throughput: the paper's direct-sine run (population 100, 10 s flights) for --generations
   generations, with 1 and 2 threads, and with 1 master + 1 and + 2 MPI workers (one thread
   each). Evaluations per second over the whole command (start-up and output files included);
   best of --repeats.
2. Batch size: 1 master + 2 workers with --batch 1, 2, 4, 8.
3. Rank 0's cost per batch: flights of one step (the evaluation costs nothing), population
   1000, batches of 1, 4, 16 and 64, so that the run measures only what rank 0 does for a batch
   (c_B: messages and journal; the `orni: MPI:` line splits the two) and the latency a batch's
   round trip adds for its worker (L: the round trip less its flights' cost).
4. A projection to 64 and 512 workers (--workers) from those figures and bench/cost_growth's
   CSVs (--growth): every parameter measured, none assumed (see projection()).

Python 3 standard library only; mpirun from openmpi-bin. The machine is shared with other
builds: every figure is the best of its repeats, and each run prints the load average.
"""
import argparse
import math
import os
import re
import shutil
import sqlite3
import subprocess
import tempfile
import time

# --bind-to none: with 2 ranks OpenMPI pins each to a core, and on a shared VM a pinned worker
# cannot leave a core that another job (or the slower of the two vCPUs) holds.
MPIRUN = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-q", "--bind-to", "none"]
STATS = re.compile(r"orni: MPI: (\d+) batches to (\d+) workers \(busy (\d+) % of the time, "
                   r"([0-9.]+) ms from sending a batch to its results\); rank 0 ([0-9.]+) ms a "
                   r"batch on messages, ([0-9.]+) ms on the journal \((\d+) commits\)")


def run(orni, args, mpi_ranks=0, threads=1):
    """One `orni evolve`; returns wall time, evaluations and the MPI stats (if any)."""
    d = tempfile.mkdtemp(prefix="orni_scaling_")
    cmd = [orni, "evolve", "--threads", str(threads), "--out", d] + args
    if mpi_ranks:
        cmd = MPIRUN + ["-np", str(mpi_ranks)] + cmd + ["--mpi"]
    t0 = time.time()
    p = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.time() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr}")
    con = sqlite3.connect(os.path.join(d, "run.db"))
    evals = con.execute("select count(*) from individuals where inherited = 0").fetchone()[0]
    eval_wall = con.execute("select sum(wall_s) from generations").fetchone()[0]
    con.close()
    shutil.rmtree(d)
    out = {"wall": wall, "evals": evals, "eval_wall": eval_wall, "load": os.getloadavg()[0]}
    m = STATS.search(p.stderr)
    if m:
        out.update(batches=int(m[1]), busy_pct=int(m[3]), round_trip_ms=float(m[4]),
                   msg_ms=float(m[5]), journal_ms=float(m[6]), commits=int(m[7]))
    return out


def best(runs):
    return min(runs, key=lambda r: r["wall"])


def throughput(a):
    paper = ["--preset", "direct-sine", "--generations", str(a.generations)]
    configs = [("1 thread", 0, 1), ("2 threads", 0, 2), ("1 master + 1 MPI worker", 2, 1),
               ("1 master + 2 MPI workers", 3, 1)]
    res = {}
    for rep in range(a.repeats):
        for name, ranks, threads in configs:
            r = run(a.orni, paper, ranks, threads)
            print(f"  {name}: {r['evals'] / r['wall']:.1f} eval/s (wall {r['wall']:.1f} s, "
                  f"load {r['load']:.1f})", flush=True)
            res.setdefault(name, []).append(r)
    print(f"\n| configuration | wall (s) | evaluations | evaluations/s | vs 1 thread |"
          f" workers busy |")
    print("|---|---:|---:|---:|---:|---:|")
    base = None
    for name, _, _ in configs:
        r = best(res[name])
        rate = r["evals"] / r["wall"]
        base = base or rate
        busy = f"{r['busy_pct']} %" if "busy_pct" in r else ""
        print(f"| {name} | {r['wall']:.1f} | {r['evals']} | {rate:.1f} | {rate / base:.2f} |"
              f" {busy} |")
    one = best(res["1 master + 1 MPI worker"])
    two = best(res["1 master + 2 MPI workers"])
    print(f"\n1 + 2 workers against 1 + 1: {one['wall'] / two['wall']:.2f}x (target >= 1.8)")
    t1 = best(res["1 thread"])
    return t1["wall"] / t1["evals"]


def batches(a):
    paper = ["--preset", "direct-sine", "--generations", str(max(5, a.generations // 2))]
    print("\n| --batch (1 master + 2 workers) | evaluations/s | workers busy | commits |")
    print("|---:|---:|---:|---:|")
    for b in (1, 2, 4, 8):
        rs = [run(a.orni, paper + ["--batch", str(b)], 3, 1) for _ in range(a.repeats)]
        r = best(rs)
        print(f"| {b} | {r['evals'] / r['wall']:.1f} | {r['busy_pct']} % | {r['commits']} |",
              flush=True)


def overhead(a):
    """Rank 0's time per batch, and a batch's round trip, when evaluating costs almost nothing
    (flights of one step): what is left is messages and the journal."""
    tiny = ["--preset", "direct-sine", "--population", "1000", "--generations", "4",
            "--set", "flight.duration_s=0.002"]
    # What the tiny flights themselves cost (world construction mostly), on one thread.
    t = min((run(a.orni, tiny, 0, 1) for _ in range(a.repeats)), key=lambda r: r["eval_wall"])
    t_tiny = t["eval_wall"] / t["evals"]
    print(f"\nA one-step flight costs {1e3 * t_tiny:.3f} ms (threaded, 1 thread, journal "
          "included).\n")
    print("| genomes a batch | batches | commits | rank 0 on messages ms/batch | rank 0 on the "
          "journal ms/batch | c_B ms | round trip ms/batch | L ms (round trip − flights) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    per_batch = {}
    for b in (1, 4, 16, 64):
        rs = [run(a.orni, tiny + ["--batch", str(b)], 3, 1) for _ in range(a.repeats)]
        r = min(rs, key=lambda x: x["msg_ms"] + x["journal_ms"])
        c_b = r["msg_ms"] + r["journal_ms"]
        lat = max(0.0, r["round_trip_ms"] - 1e3 * b * t_tiny)
        per_batch[b] = (c_b / 1e3, lat / 1e3)
        print(f"| {b} | {r['batches']} | {r['commits']} | {r['msg_ms']:.3f} |"
              f" {r['journal_ms']:.3f} | {c_b:.3f} | {r['round_trip_ms']:.3f} | {lat:.3f} |",
              flush=True)
    return per_batch


def projection(a, t_eval_s, per_batch):
    """T_gen = t_serial + max(ceil(N / (B W)) (B t_eval + L), (N / B) c_B): the workers' share
    (each batch costs its flights and its round trip's latency L) and rank 0's share of a
    generation, whichever is longer, plus rank 0's work between generations (planning the next
    generation, completing this one: the workers wait). Every parameter is measured: t_eval by
    the throughput runs above (or --t-eval), c_B and L by the overhead runs, the cable-literal
    flight and t_serial by bench/cost_growth (--growth)."""
    workers = [int(w) for w in a.workers.split(",")]
    print(f"\nProjection: t_eval {1e3 * t_eval_s:.1f} ms (direct-sine, 10 s), "
          f"{1e3 * a.t_eval_literal:.0f} ms (cable-literal, 4 s); t_serial "
          f"{1e3 * a.serial_100:.1f} ms (population 100), {1e3 * a.serial_10000:.0f} ms (10 000); "
          "c_B and L as measured above (interpolated between batch sizes).\n")
    print("| run | N / generation | B | W | T_gen (s) | evaluations/s | speed-up | limited by |")
    print("|---|---:|---:|---:|---:|---:|---:|---|")

    def at(b, k):  # measured, or interpolated linearly between the measured batch sizes
        ks = sorted(per_batch)
        if b in per_batch:
            return per_batch[b][k]
        lo = max([x for x in ks if x < b], default=ks[0])
        hi = min([x for x in ks if x > b], default=ks[-1])
        if lo == hi:
            return per_batch[lo][k]
        return per_batch[lo][k] + (per_batch[hi][k] - per_batch[lo][k]) * (b - lo) / (hi - lo)

    cases = [("paper direct-sine: pop 100, 10 s flights", "paper", 40, t_eval_s, 2,
              a.serial_100),
             ("direct-sine, pop 10 000, 10 s flights", "pop 10 000", 4000, t_eval_s, 4,
              a.serial_10000),
             ("direct-sine, pop 10 000, 10 s flights", "pop 10 000", 4000, t_eval_s, 16,
              a.serial_10000),
             ("cable-literal, pop 10 000, 4 s flights", "cable-literal pop 10 000", 4000,
              a.t_eval_literal, 4, a.serial_10000)]
    stars = []
    plot_rows = []
    for name, short, n, te, b, serial in cases:
        c_b, lat = at(b, 0), at(b, 1)

        def t_gen(w):
            work = math.ceil(n / (b * w)) * (b * te + lat)
            rank0 = (n / b) * c_b
            lim = "workers" if work >= rank0 else "rank 0"
            if math.ceil(n / b) < w:
                lim = f"batches ({math.ceil(n / b)} a generation)"
            return serial + max(work, rank0), lim

        one = t_gen(1)[0]
        for w in workers:
            t, lim = t_gen(w)
            print(f"| {name} | {n} | {b} | {w} | {t:.3f} | {n / t:.0f} | {one / t:.1f} | {lim} |")
        w = 1
        while w <= max(workers):  # the figure: every power of two
            plot_rows.append((f"{short}, B = {b}", w, one / t_gen(w)[0]))
            w *= 2
        stars.append((name, b, te, lat, c_b, (b * te + lat) / c_b))
    csv_path = os.path.join(a.growth, "projection.csv")
    with open(csv_path, "w") as f:
        f.write("run,workers,speedup\n")
        for name, w, s in plot_rows:
            f.write(f"{name.replace(',', ';')},{w},{s:.6g}\n")
    plotter = a.plotter or os.path.join(os.path.dirname(a.orni), "..", "bench", "cost_growth")
    if os.path.exists(plotter):
        subprocess.run([plotter, "--plot-projection", csv_path, "--out", a.growth], check=True,
                       stdout=subprocess.DEVNULL)
        print(f"\n{csv_path}, figure {os.path.join(a.growth, 'mpi_projection.png')}")
    else:
        print(f"\n{csv_path} (no figure: {plotter} is not built)")
    print()
    for name, b, te, lat, c_b, w_star in stars:
        print(f"- {name}, B = {b}: rank 0 becomes the bottleneck at W* = (B t_eval + L) / c_B = "
              f"({b} x {1e3 * te:.1f} + {1e3 * lat:.2f}) ms / {1e3 * c_b:.3f} ms = {w_star:.0f} "
              "workers")


def read_csv(path):
    import csv
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def from_growth(a):
    """The projection's parameters that this script does not measure itself, from
    bench/cost_growth's CSVs: a cable-literal flight's cost (its per-step cost at its longest
    measured flight, times the steps of a 4 s flight) and rank 0's work between generations
    (planning the next generation and completing this one: growth_population.csv's plan_ms +
    complete_ms, interpolated log-log in the population; the results' journaling is part of
    c_B, measured below)."""
    time_csv = os.path.join(a.growth, "growth_time.csv")
    pop_csv = os.path.join(a.growth, "growth_population.csv")
    times = read_csv(time_csv)
    direct10 = [r for r in times if r["model"] == "direct" and float(r["simulated_s"]) == 10]
    a.t_eval_demo = float(direct10[0]["cpu_ms"]) / 1e3 if direct10 else None
    if a.t_eval_literal is None:
        rows = [r for r in times if r["model"] == "cable-literal"]
        if not rows:
            raise SystemExit(f"{time_csv}: no cable-literal rows (run build/bench/cost_growth)")
        r = max(rows, key=lambda r: float(r["simulated_s"]))
        steps_per_s = float(r["steps"]) / float(r["simulated_s"])
        a.t_eval_literal = float(r["us_per_step"]) * 1e-6 * 4.0 * steps_per_s
        print(f"t_eval cable-literal, 4 s flight: {a.t_eval_literal:.3f} s (from {time_csv})")
    pts = sorted((int(r["population"]), (float(r["plan_ms"]) + float(r["complete_ms"])) / 1e3)
                 for r in read_csv(pop_csv))
    if len(pts) < 2:
        raise SystemExit(f"{pop_csv}: needs two populations or more (run build/bench/cost_growth)")

    def serial(n):  # log-log through the two measured populations around n (or nearest)
        i = 1
        while i < len(pts) - 1 and pts[i][0] < n:
            i += 1
        (n0, s0), (n1, s1) = pts[i - 1], pts[i]
        return s0 * (n / n0) ** (math.log(s1 / s0) / math.log(n1 / n0))

    if a.serial_100 is None:
        a.serial_100 = serial(100)
    if a.serial_10000 is None:
        a.serial_10000 = serial(10000)
    print(f"rank 0 between generations: {1e3 * a.serial_100:.1f} ms at population 100, "
          f"{1e3 * a.serial_10000:.0f} ms at 10 000 (from {pop_csv})")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--orni", default="build/apps/orni")
    ap.add_argument("--generations", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-batches", action="store_true")
    ap.add_argument("--skip-overhead", action="store_true")
    ap.add_argument("--t-eval", type=float, default=None,
                    help="seconds per 10 s direct-sine evaluation (default: measured)")
    ap.add_argument("--plotter", default=None,
                    help="cost_growth binary that draws the projection (default: beside --orni)")
    ap.add_argument("--workers", default="1,2,8,64,512",
                    help="worker counts of the projection")
    ap.add_argument("--growth", default="docs/figures",
                    help="directory of bench/cost_growth's CSVs: the projection's per-evaluation "
                         "costs of the other models and rank 0's work between generations")
    ap.add_argument("--t-eval-literal", type=float, default=None,
                    help="seconds per 4 s cable-literal evaluation (default: from --growth)")
    ap.add_argument("--serial-100", type=float, default=None,
                    help="rank 0's seconds between generations at population 100 "
                         "(default: from --growth)")
    ap.add_argument("--serial-10000", type=float, default=None,
                    help="the same at population 10 000 (default: from --growth)")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    from_growth(a)
    t_eval = a.t_eval
    if not a.skip_throughput:
        t_eval = throughput(a)
    if not a.skip_batches:
        batches(a)
    if not a.skip_overhead:
        per_batch = overhead(a)
        if t_eval is None:  # not measured here: the whole 10 s demo flight, an upper bound
            t_eval = a.t_eval_demo
            print(f"t_eval: the 10 s direct demo flight, {1e3 * t_eval:.1f} ms (from --growth)")
        projection(a, t_eval, per_batch)


if __name__ == "__main__":
    main()
