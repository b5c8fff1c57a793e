#!/usr/bin/python3
"""The reality-gap benchmark (issue 15): optimisers on the simulated stand in fast mode.

For each gap level (orni rig-sim --gap): calibrate the stand's servos, evolve in simulation
under those limits with the stand's score (the seeding run; its evaluations are the simulator's
cost), run each optimiser for each seed on the noisy plant, find the ground truth (the best lift
measured by long runs on the plant with its noise cut to 1 count and no drift, recorded with how
it was found), and report trials to 90 % of the ground truth, the best fraction at 10/30/100/300
trials, the stand time (trials plus cool-downs, from the journal) and the simulator's
evaluations used; and the figure (best-so-far against trials, median and range over seeds, one
line per optimiser, one panel per gap), drawn by build/bench/stand_gap_plot. Not run in CI.

  /usr/bin/python3 bench/stand_gap.py --orni build/apps/orni --workdir /tmp/stand-gap \\
      [--gaps none,mild,severe] [--optimizers ga,ga-seeded,cmaes,bobyqa,dlib,ite,ite-bobyqa] \\
      [--seeds 5] [--budget 300] [--truth-budget 1500] [--repertoire-budget 4000] \\
      [--only prepare|runs|truth|report] [--out docs/figures/stand_gap]

ite and ite-bobyqa search a repertoire built per gap in simulation under that gap's limits with
the stand's score (orni repertoire build: MAP-Elites; its simulator evaluations are reported as
the seeding run's are). An optimiser named NAME-old is reported from journals GAP/NAME-old-sSEED
that an earlier binary left (never run: e.g. bobyqa-old, BOBYQA before its start and
convergence were fixed).

Resumable and safe to cut off: every run is its own journal under WORKDIR (GAP/OPT-sSEED/run.db,
GAP/truth-OPT/run.db), marked `done` when it finished; an unfinished one is continued with
`orni evolve --resume`, a finished one is not run again. The raw results are the journals; each
finished run also appends a line to WORKDIR/results.jsonl. The report (--only report, or the
end of a whole run) reads whatever journals exist, so a cut-off benchmark still yields numbers
(unfinished runs are counted to the trials they reached and named as such). Order: the seeds
outermost (seed 1 on every gap and optimiser, then seed 2, ...), so a cut-off run is balanced;
the ground truth after them (--only truth runs it alone, e.g. in a second process).
"""
import argparse
import json
import os
import shutil
import sqlite3
import statistics
import subprocess
import sys
import time

PRESET = "direct-sine"
SIM_POP, SIM_GENS = 20, 10
GA_POP = 20
CHECKPOINTS = [10, 30, 100, 300]
TRUTH_OPTIMIZERS = ["cmaes", "bobyqa"]
# Rig evaluations per trial re-played against the journal's cool-down: see evaluations().


def log_line(workdir, msg):
    line = "%s %s" % (time.strftime("%H:%M:%S", time.gmtime()), msg)
    print(line)
    sys.stdout.flush()
    with open(os.path.join(workdir, "progress.log"), "a") as f:
        f.write(line + "\n")


def run(cmd, log, nice):
    """Runs cmd niced, output to log; returns (ok, wall seconds)."""
    t0 = time.time()
    with open(log, "a") as f:
        f.write("$ %s\n" % " ".join(cmd))
        f.flush()
        r = subprocess.run(["nice", "-n", str(nice)] + cmd, stdout=f, stderr=subprocess.STDOUT)
    return r.returncode == 0, time.time() - t0


def evaluations(db):
    """(measured fitness or None, origin) of every evaluation, in order; stand time; trials."""
    c = sqlite3.connect("file:%s?mode=ro" % db, uri=True)
    rows = c.execute("SELECT fitness, ok, origin FROM individuals WHERE inherited = 0 "
                     "AND fitness IS NOT NULL ORDER BY id").fetchall()
    stand, trials = 0.0, 0
    for dur, summary in c.execute("SELECT duration_s, summary FROM trials ORDER BY id"):
        stand += dur + json.loads(summary).get("cooldown_s", 0.0)
        trials += 1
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


def prepare(orni, gd, gap, nice):
    """The gap's servo limits and its seeding run in simulation (both once)."""
    stand = "sim:preset=%s,gap=%s" % (PRESET, gap)
    limits = os.path.join(gd, "limits.toml")
    if not os.path.exists(limits):
        ok, _ = run([orni, "calibrate", "servos", "--link", stand + ",seed=1000", "--out", limits],
                    os.path.join(gd, "calibrate.log"), nice)
        if not ok:
            sys.exit("FAIL: calibrating the %s stand (see %s/calibrate.log)" % (gap, gd))
    simdb = os.path.join(gd, "sim", "run.db")
    if not os.path.exists(os.path.join(gd, "sim", "done")):
        shutil.rmtree(os.path.dirname(simdb), ignore_errors=True)
        ok, _ = run([orni, "evolve", "--preset", PRESET, "--limits", limits, "--table-policy", "scale",
                     "--set", "flight.score=stand", "--population", str(SIM_POP), "--generations",
                     str(SIM_GENS), "--threads", "1", "--out", os.path.dirname(simdb)],
                    os.path.join(gd, "sim.log"), nice)
        if not ok:
            sys.exit("FAIL: the %s seeding run (see %s/sim.log)" % (gap, gd))
        open(os.path.join(gd, "sim", "done"), "w").close()
    return stand, limits, simdb


def prepare_repertoire(orni, gd, limits, budget, nice):
    """The gap's repertoire: MAP-Elites in simulation under its limits (once; resumed if cut)."""
    rdir = os.path.join(gd, "repertoire")
    rep = os.path.join(rdir, "repertoire.json")
    if os.path.exists(os.path.join(rdir, "done")):
        return rep
    if os.path.exists(os.path.join(rdir, "run.db")):
        cmd = [orni, "repertoire", "build", "--resume", "--threads", "1", "--out", rdir]
    else:
        shutil.rmtree(rdir, ignore_errors=True)
        cmd = [orni, "repertoire", "build", "--preset", PRESET, "--limits", limits, "--table-policy",
               "scale", "--set", "flight.score=stand", "--budget", str(budget), "--threads", "1",
               "--out", rdir]
    ok, wall = run(cmd, os.path.join(gd, "repertoire.log"), nice)
    if not ok:
        sys.exit("FAIL: the %s repertoire (see %s/repertoire.log)" % (os.path.basename(gd), gd))
    open(os.path.join(rdir, "done"), "w").write("%.1f\n" % wall)
    return rep


def repertoire_evaluations(gd):
    rep = os.path.join(gd, "repertoire", "repertoire.json")
    if not os.path.exists(rep):
        return None
    with open(rep) as f:
        r = json.load(f)
    return r["evaluations"], len(r["elites"])


def optimizer_command(orni, opt, link, limits, simdb, seed, budget, odir, rep=None):
    base = [orni, "evolve", "--backend", "rig", "--link", link, "--limits", limits,
            "--table-policy", "scale", "--seed", str(seed), "--out", odir]
    if opt in ("ga", "ga-seeded"):
        gens = 1 + -(-(budget - GA_POP) // 8)  # 20, then 8 new a generation
        cmd = base + ["--population", str(GA_POP), "--generations", str(gens)]
        return cmd + (["--seed-from", simdb] if opt == "ga-seeded" else [])
    if opt in ("ite", "ite-bobyqa"):
        return base + ["--optimizer", opt, "--budget", str(budget), "--repertoire", rep,
                       "--remeasure-every", "10"]
    return base + ["--optimizer", opt, "--budget", str(budget), "--seed-from", simdb,
                   "--remeasure-every", "10"]


def run_one(a, orni, gd, name, link, cmd):
    """One journal: started, continued (--resume) or left alone when done. Returns ok."""
    odir = os.path.join(gd, name)
    db = os.path.join(odir, "run.db")
    if os.path.exists(os.path.join(odir, "done")):
        return True
    if os.path.exists(db):
        cmd = [orni, "evolve", "--resume", db, "--link", link]
        what = "resuming"
    else:
        shutil.rmtree(odir, ignore_errors=True)
        what = "starting"
    log_line(a.workdir, "%s %s/%s" % (what, os.path.basename(gd), name))
    ok, wall = run(cmd, odir + ".log", a.nice)
    if not ok:
        log_line(a.workdir, "FAILED %s/%s (see %s.log)" % (os.path.basename(gd), name, odir))
        return False
    open(os.path.join(odir, "done"), "w").write("%.1f\n" % wall)
    ev, stand_s, trials = evaluations(db)
    with open(os.path.join(a.workdir, "results.jsonl"), "a") as f:
        f.write(json.dumps({"gap": os.path.basename(gd), "run": name, "wall_s": wall,
                            "evaluations": len(ev), "trials": trials, "stand_time_s": stand_s,
                            "best_so_far": best_so_far(ev)}) + "\n")
    log_line(a.workdir, "done %s/%s: %d evaluations, %.0f s wall, best %.4f N" %
             (os.path.basename(gd), name, len(ev), wall, max([f for f, _ in ev if f is not None] or [float("nan")])))
    return True


def truth_of(gd, budget):
    """The ground truth: the best any truth run measured, and how it was found."""
    truth, how = float("-inf"), ""
    for opt in TRUTH_OPTIMIZERS + ["dlib"]:
        db = os.path.join(gd, "truth-" + opt, "run.db")
        if not os.path.exists(db):
            continue
        ev, _, _ = evaluations(db)
        vals = [f for f, _ in ev if f is not None]
        if vals and max(vals) > truth:
            done = os.path.exists(os.path.join(gd, "truth-" + opt, "done"))
            truth = max(vals)
            how = "%s, %d trials%s on the plant with 1 count of noise and no drift, from the seeding run's best" % (
                opt, len(ev), "" if done else " (unfinished)")
    return truth, how


def run_summary(gd, name, truth, budget):
    odir = os.path.join(gd, name)
    db = os.path.join(odir, "run.db")
    if not os.path.exists(db):
        return None
    ev, stand_s, trials = evaluations(db)
    bsf = best_so_far(ev)[:budget]
    to90 = next((i + 1 for i, v in enumerate(bsf) if v >= 0.9 * truth), None)
    at = {k: (bsf[k - 1] / truth if len(bsf) >= k else None) for k in CHECKPOINTS}
    return {"run": name, "done": os.path.exists(os.path.join(odir, "done")), "evaluations": len(bsf),
            "trials_to_90": to90, "fraction_at": at, "stand_time_s": stand_s, "trials": trials,
            "best_so_far": bsf}


def markdown_table(gap, g, budget):
    """The gap's table for docs/performance.md: finished runs only."""
    out = ["%s gap: ground truth %.3f N (%s)" % (gap, g["ground_truth_N"], g["found_by"]), "",
           "| optimiser | seeds | trials to 90 %% (per seed) | best fraction at 10 / 30 / 100 / %d, median (range) | "
           "stand time, s (median) | sim evaluations |" % budget,
           "|---|---:|---|---|---:|---:|"]
    for opt, o in g["optimizers"].items():
        full = [r for r in o["runs"] if r["done"]]
        if not full:
            continue
        cells = []
        for k in CHECKPOINTS:
            v = sorted(r["fraction_at"][k] for r in full if r["fraction_at"].get(k) is not None)
            cells.append("%.2f (%.2f–%.2f)" % (statistics.median(v), v[0], v[-1]) if v else "–")
        out.append("| `%s` | %d | %s | %s | %.0f | %s |" % (
            opt, len(full), " ".join(str(r["trials_to_90"]) if r["trials_to_90"] else "–" for r in full),
            " / ".join(cells), statistics.median(r["stand_time_s"] for r in full), o["sim_evaluations"]))
    return "\n".join(out) + "\n"


def sim_evaluations_of(opt, gd, seeding):
    """The simulator's evaluations an optimiser used: none, the seeding run's or the repertoire's."""
    if opt == "ga":
        return 0
    if opt in ("ite", "ite-bobyqa"):
        r = repertoire_evaluations(gd)
        return r[0] if r else None
    return seeding


def report(a, gaps, opts, sim_ns):
    rep = {"preset": PRESET, "budget": a.budget, "seeds": a.seeds, "truth_budget": a.truth_budget, "gaps": {}}
    csv_rows, md = [], []
    for gap in gaps:
        gd = os.path.join(a.workdir, gap)
        truth, how = truth_of(gd, a.truth_budget)
        if truth == float("-inf"):
            print("gap %s: no ground truth yet" % gap)
            continue
        rinfo = repertoire_evaluations(gd)
        g = {"ground_truth_N": truth, "found_by": how, "sim_evaluations": sim_ns.get(gap),
             "repertoire": {"evaluations": rinfo[0], "elites": rinfo[1]} if rinfo else None,
             "optimizers": {}}
        print("gap %s: ground truth %.4f N (%s); seeding run %s sim evaluations" % (gap, truth, how, sim_ns.get(gap)))
        for opt in opts:
            rows = [r for r in (run_summary(gd, "%s-s%d" % (opt, s), truth, a.budget)
                                for s in range(1, a.seeds + 1)) if r]
            if not rows:
                continue
            full = [r for r in rows if r["done"]]
            to90 = [r["trials_to_90"] for r in full]
            g["optimizers"][opt] = {"runs": rows, "sim_evaluations": sim_evaluations_of(opt, gd, sim_ns.get(gap))}
            for r in full:  # the figure, like the tables: finished runs only
                for i, v in enumerate(r["best_so_far"]):
                    if v > float("-inf"):
                        csv_rows.append((gap, opt, int(r["run"].rsplit("-s", 1)[1]), i + 1, v / truth))
            def med(k):
                v = [r["fraction_at"][k] for r in full if r["fraction_at"][k] is not None]
                return "%.2f" % statistics.median(v) if v else "-"
            reached = sorted(t for t in to90 if t)
            print("  %-10s %d finished%s | trials to 90%%: %s (%d/%d reached; median %s) | best fraction "
                  "median at 10/30/100/300: %s %s %s %s | stand time median %s s over %s evaluations | sim evals %s" % (
                      opt, len(full), "" if len(full) == len(rows) else " + %d unfinished" % (len(rows) - len(full)),
                      " ".join(str(t) if t else "-" for t in to90), len(reached), len(full),
                      statistics.median([t if t else 10 ** 9 for t in to90]) if len(reached) * 2 > len(full) else "not reached",
                      med(10), med(30), med(100), med(300),
                      "%.0f" % statistics.median(r["stand_time_s"] for r in full) if full else "-",
                      statistics.median(r["evaluations"] for r in full) if full else "-",
                      g["optimizers"][opt]["sim_evaluations"]))
        rep["gaps"][gap] = g
        md.append(markdown_table(gap, g, a.budget))
    with open(os.path.join(a.workdir, "stand_gap.json"), "w") as f:
        json.dump(rep, f, indent=1)
    with open(os.path.join(a.workdir, "stand_gap.md"), "w") as f:
        f.write("\n".join(md))
    csv = os.path.join(a.workdir, "best_so_far.csv")
    with open(csv, "w") as f:
        f.write("gap,optimizer,seed,trial,fraction\n")
        for row in csv_rows:
            f.write("%s,%s,%d,%d,%.6g\n" % row)
    plotter = a.plotter or os.path.join(os.path.dirname(os.path.abspath(a.orni)), "..", "bench", "stand_gap_plot")
    stem = a.out or os.path.join(a.workdir, "stand_gap")
    if csv_rows and os.path.exists(plotter):
        os.makedirs(os.path.dirname(os.path.abspath(stem)), exist_ok=True)
        subprocess.run([plotter, csv, stem, str(a.budget)], check=True, stdout=subprocess.DEVNULL)
        print("figure %s.svg/.png (from %s)" % (stem, csv))
    else:
        print("%s (no figure: %s is not built)" % (csv, plotter))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--orni", required=True)
    ap.add_argument("--workdir", required=True)
    ap.add_argument("--gaps", default="none,mild,severe")
    ap.add_argument("--optimizers", default="ga,ga-seeded,cmaes,bobyqa,dlib")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=1,
                    help="runs: start at this seed (a second process taking later seeds)")
    ap.add_argument("--budget", type=int, default=300)
    ap.add_argument("--truth-budget", type=int, default=1500)
    ap.add_argument("--repertoire-budget", type=int, default=4000,
                    help="simulator evaluations of each gap's repertoire (ite, ite-bobyqa)")
    ap.add_argument("--truth-optimizers", default=",".join(TRUTH_OPTIMIZERS))
    ap.add_argument("--only", choices=["prepare", "runs", "truth", "report"], default=None)
    ap.add_argument("--nice", type=int, default=15)
    ap.add_argument("--plotter", default="")
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    orni = os.path.abspath(a.orni)
    a.workdir = os.path.abspath(a.workdir)
    os.makedirs(a.workdir, exist_ok=True)
    gaps, opts = a.gaps.split(","), a.optimizers.split(",")
    setup, sim_ns = {}, {}
    for gap in gaps:
        gd = os.path.join(a.workdir, gap)
        os.makedirs(gd, exist_ok=True)
        if a.only != "report":
            setup[gap] = prepare(orni, gd, gap, a.nice)
            if any(o in ("ite", "ite-bobyqa") for o in opts) and a.only in (None, "prepare", "runs"):
                setup[gap] = setup[gap] + (prepare_repertoire(orni, gd, setup[gap][1], a.repertoire_budget, a.nice),)
            else:
                setup[gap] = setup[gap] + (None,)
        if os.path.exists(os.path.join(gd, "sim", "run.db")):
            sim_ns[gap] = sim_evaluations(os.path.join(gd, "sim", "run.db"))
    if a.only in (None, "runs"):
        for seed in range(a.first_seed, a.seeds + 1):
            for gap in gaps:
                stand, limits, simdb, rep = setup[gap]
                link = "%s,seed=%d" % (stand, seed)
                for opt in opts:
                    if opt.endswith("-old"):
                        continue  # an earlier binary's journals, reported, never run
                    name = "%s-s%d" % (opt, seed)
                    run_one(a, orni, os.path.join(a.workdir, gap), name, link,
                            optimizer_command(orni, opt, link, limits, simdb, seed, a.budget,
                                              os.path.join(a.workdir, gap, name), rep))
    if a.only in (None, "truth"):
        for gap in gaps:
            stand, limits, simdb, _ = setup[gap]
            quiet = stand + ",seed=1,loadcell.noise_counts=1,loadcell.drift_counts=0"
            for opt in a.truth_optimizers.split(","):
                tdir = os.path.join(a.workdir, gap, "truth-" + opt)
                run_one(a, orni, os.path.join(a.workdir, gap), "truth-" + opt, quiet,
                        [orni, "evolve", "--backend", "rig", "--link", quiet, "--limits", limits,
                         "--table-policy", "scale", "--optimizer", opt, "--budget", str(a.truth_budget),
                         "--seed-from", simdb, "--out", tdir])
    if a.only in (None, "report"):
        report(a, gaps, opts, sim_ns)


if __name__ == "__main__":
    main()
