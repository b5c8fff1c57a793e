#!/usr/bin/python3
"""The reality-gap benchmark (issue 15): optimisers on the simulated stand in fast mode.

For each gap level (orni rig-sim --gap): calibrate the stand's servos, evolve in simulation
under those limits with the stand's score (the seeding run; its evaluations are the simulator's
cost), find the ground truth (the best lift measured by long runs on the noise-free plant,
recorded with how it was found), then run each optimiser for each seed on the noisy plant and
report trials to 90 % of the ground truth, the best fraction at 10/30/100/300 trials, the stand
time (trials plus cool-downs, from the journal) and the simulator's evaluations used; and a
figure per gap of best-so-far against trials (median and range over seeds, one line per
optimiser). Fast mode only: a few minutes per gap on one core. Not run in CI.

  /usr/bin/python3 bench/stand_gap.py --orni build/apps/orni --workdir /tmp/stand-gap \\
      [--gaps none,mild,severe] [--optimizers ga,ga-seeded,cmaes,bobyqa] [--seeds 5] \\
      [--budget 100] [--truth-budget 600] [--out docs/figures/stand_gap]
"""
import argparse
import json
import os
import sqlite3
import statistics
import subprocess
import sys
import time

PRESET = "direct-sine"
SIM_POP, SIM_GENS = 20, 10
GA_POP = 20
CHECKPOINTS = [10, 30, 100, 300]


def run(cmd, log):
    t0 = time.time()
    with open(log, "w") as f:
        r = subprocess.run(["nice", "-n", "10"] + cmd, stdout=f, stderr=subprocess.STDOUT)
    if r.returncode != 0:
        sys.exit("FAIL (%d): %s (see %s)" % (r.returncode, " ".join(cmd), log))
    return time.time() - t0


def evaluations(db):
    """(measured fitness or None, origin) of every evaluation, in order, and the stand time."""
    c = sqlite3.connect("file:%s?mode=ro" % db, uri=True)
    rows = c.execute("SELECT fitness, ok, origin FROM individuals WHERE inherited = 0 "
                     "AND fitness IS NOT NULL ORDER BY id").fetchall()
    stand = 0.0
    trials = 0
    for dur, summary in c.execute("SELECT duration_s, summary FROM trials ORDER BY id"):
        s = json.loads(summary)
        stand += dur + s.get("cooldown_s", 0.0)
        trials += 1
    sim_evals = None
    c.close()
    return [(f if ok else None, o) for f, ok, o in rows], stand, trials


def best_so_far(evals):
    out, best = [], float("-inf")
    for f, _ in evals:
        if f is not None:
            best = max(best, f)
        out.append(best)
    return out


def sim_evaluations(db):
    c = sqlite3.connect("file:%s?mode=ro" % db, uri=True)
    n = c.execute("SELECT COUNT(*) FROM individuals WHERE inherited = 0 AND fitness IS NOT NULL").fetchone()[0]
    c.close()
    return n


def svg_figure(path, title, series, truth, budget):
    """series: {name: [best-so-far list per seed]} -> median line and min..max band."""
    W, H, L, R, T, B = 640, 400, 60, 150, 30, 40
    colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"]
    ys = [v / truth for runs in series.values() for r in runs for v in r if v > float("-inf")]
    ylo, yhi = min(0.0, min(ys)), max(1.05, max(ys))
    x = lambda i: L + (W - L - R) * i / max(1, budget - 1)
    y = lambda v: T + (H - T - B) * (1 - (v - ylo) / (yhi - ylo))
    out = ['<svg xmlns="http://www.w3.org/2000/svg" width="%d" height="%d" font-family="sans-serif" font-size="11">' % (W, H),
           '<rect width="100%" height="100%" fill="white"/>',
           '<text x="%d" y="18" font-size="13">%s</text>' % (L, title)]
    for frac in [0, 0.5, 0.9, 1.0]:
        if ylo <= frac <= yhi:
            out.append('<line x1="%d" x2="%d" y1="%.1f" y2="%.1f" stroke="#bbb" stroke-dasharray="%s"/>' %
                       (L, W - R, y(frac), y(frac), "4,3" if frac == 0.9 else "1,0"))
            out.append('<text x="%d" y="%.1f" text-anchor="end">%.1f</text>' % (L - 4, y(frac) + 4, frac))
    for k in [1, 10, 30, 100, 300]:
        if k <= budget:
            out.append('<text x="%.1f" y="%d" text-anchor="middle">%d</text>' % (x(k - 1), H - B + 14, k))
    out.append('<text x="%d" y="%d" text-anchor="middle">trials (evaluations on the stand)</text>' % ((L + W - R) / 2, H - 8))
    out.append('<text x="14" y="%d" transform="rotate(-90 14 %d)" text-anchor="middle">best-so-far / ground truth</text>' % (H / 2, H / 2))
    for n, (name, runs) in enumerate(series.items()):
        col = colours[n % len(colours)]
        m = min(len(r) for r in runs)
        med, lo, hi = [], [], []
        for i in range(m):
            vals = [r[i] / truth for r in runs if r[i] > float("-inf")]
            if not vals:
                continue
            med.append((i, statistics.median(vals)))
            lo.append((i, min(vals)))
            hi.append((i, max(vals)))
        band = " ".join("%.1f,%.1f" % (x(i), y(v)) for i, v in hi) + " " + \
            " ".join("%.1f,%.1f" % (x(i), y(v)) for i, v in reversed(lo))
        out.append('<polygon points="%s" fill="%s" fill-opacity="0.15" stroke="none"/>' % (band, col))
        out.append('<polyline points="%s" fill="none" stroke="%s" stroke-width="2"/>' %
                   (" ".join("%.1f,%.1f" % (x(i), y(v)) for i, v in med), col))
        out.append('<text x="%d" y="%d" fill="%s">%s</text>' % (W - R + 10, T + 16 * (n + 1), col, name))
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--orni", required=True)
    ap.add_argument("--workdir", required=True)
    ap.add_argument("--gaps", default="none,mild,severe")
    ap.add_argument("--optimizers", default="ga,ga-seeded,cmaes,bobyqa")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budget", type=int, default=100)
    ap.add_argument("--truth-budget", type=int, default=600)
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    orni = os.path.abspath(a.orni)
    os.makedirs(a.workdir, exist_ok=True)
    report = {"preset": PRESET, "budget": a.budget, "seeds": a.seeds, "gaps": {}}
    for gap in a.gaps.split(","):
        gd = os.path.join(a.workdir, gap)
        os.makedirs(gd, exist_ok=True)
        stand = "sim:preset=%s,gap=%s" % (PRESET, gap)
        limits = os.path.join(gd, "limits.toml")
        if not os.path.exists(limits):
            run([orni, "calibrate", "servos", "--link", stand + ",seed=1000", "--out", limits],
                os.path.join(gd, "calibrate.log"))
        simdb = os.path.join(gd, "sim", "run.db")
        if not os.path.exists(simdb):
            run([orni, "evolve", "--preset", PRESET, "--limits", limits, "--table-policy", "scale",
                 "--set", "flight.score=stand", "--population", str(SIM_POP), "--generations",
                 str(SIM_GENS), "--threads", "1", "--out", os.path.dirname(simdb)],
                os.path.join(gd, "sim.log"))
        sim_n = sim_evaluations(simdb)
        # Ground truth: the plant nearly noise-free (1 count of noise: a cell reading exactly constant
        # counts is a stuck one; no drift; the rest of the gap kept),
        # long runs of CMA-ES and BOBYQA from the simulation's best; the best they measured.
        truth, how = float("-inf"), ""
        quiet = stand + ",seed=1,loadcell.noise_counts=1,loadcell.drift_counts=0"
        for opt in ["cmaes", "bobyqa"]:
            tdir = os.path.join(gd, "truth-" + opt)
            if not os.path.exists(os.path.join(tdir, "run.db")):
                run([orni, "evolve", "--backend", "rig", "--link", quiet, "--limits", limits,
                     "--table-policy", "scale", "--optimizer", opt, "--budget", str(a.truth_budget),
                     "--seed-from", simdb, "--out", tdir], tdir + ".log")
            ev, _, _ = evaluations(os.path.join(tdir, "run.db"))
            b = max(f for f, _ in ev if f is not None)
            if b > truth:
                truth, how = b, "%s, %d trials on the plant without drift and with 1 count of noise, from the simulation's best" % (opt, a.truth_budget)
        g = {"ground_truth_N": truth, "found_by": how, "sim_evaluations": sim_n, "optimizers": {}}
        series = {}
        for opt in a.optimizers.split(","):
            runs, rows = [], []
            for seed in range(1, a.seeds + 1):
                odir = os.path.join(gd, "%s-s%d" % (opt, seed))
                link = "%s,seed=%d" % (stand, seed)
                base = [orni, "evolve", "--backend", "rig", "--link", link, "--limits", limits,
                        "--table-policy", "scale", "--seed", str(seed), "--out", odir]
                if opt in ("ga", "ga-seeded"):
                    gens = 1 + -(-(a.budget - GA_POP) // 8)  # 20, then 8 new a generation
                    cmd = base + ["--population", str(GA_POP), "--generations", str(gens)]
                    if opt == "ga-seeded":
                        cmd += ["--seed-from", simdb]
                else:
                    cmd = base + ["--optimizer", opt, "--budget", str(a.budget), "--seed-from",
                                  simdb, "--remeasure-every", "10"]
                wall = 0.0
                if not os.path.exists(os.path.join(odir, "run.db")):
                    wall = run(cmd, odir + ".log")
                ev, stand_s, trials = evaluations(os.path.join(odir, "run.db"))
                bsf = best_so_far(ev)[: a.budget]
                runs.append(bsf)
                to90 = next((i + 1 for i, v in enumerate(bsf) if v >= 0.9 * truth), None)
                at = {k: (bsf[k - 1] / truth if len(bsf) >= k else None) for k in CHECKPOINTS}
                rows.append({"seed": seed, "trials_to_90": to90, "fraction_at": at,
                             "stand_time_s": stand_s, "trials": trials, "wall_s": wall})
            series[opt] = runs
            to90s = [r["trials_to_90"] for r in rows]
            g["optimizers"][opt] = {
                "runs": rows,
                "sim_evaluations": sim_n if opt != "ga" else 0,
                "trials_to_90_median": statistics.median([t if t else 10 ** 9 for t in to90s]),
                "reached_90": sum(1 for t in to90s if t),
            }
        report["gaps"][gap] = g
        fig = (a.out or os.path.join(a.workdir, "stand_gap")) + "-%s.svg" % gap
        os.makedirs(os.path.dirname(os.path.abspath(fig)), exist_ok=True)
        svg_figure(fig, "gap %s: best-so-far (median, range over %d seeds)" % (gap, a.seeds),
                   series, truth, a.budget)
        print("gap %s: ground truth %.4f N (%s), seeding run %d sim evaluations, figure %s" %
              (gap, truth, how, sim_n, fig))
        for opt, o in g["optimizers"].items():
            med = lambda k: statistics.median([r["fraction_at"][k] for r in o["runs"] if r["fraction_at"][k] is not None] or [float("nan")])
            print("  %-10s trials to 90%%: median %s (%d/%d reached)  best fraction at 10/30/100: %.3f %.3f %.3f"
                  "  stand time median %.0f s  sim evals %d" %
                  (opt, o["trials_to_90_median"] if o["reached_90"] * 2 > len(o["runs"]) else "-",
                   o["reached_90"], len(o["runs"]), med(10), med(30), med(100),
                   statistics.median(r["stand_time_s"] for r in o["runs"]), o["sim_evaluations"]))
        sys.stdout.flush()
    with open(os.path.join(a.workdir, "stand_gap.json"), "w") as f:
        json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
