#!/usr/bin/env python3
"""Runs the paper's three experiments with its population and generation counts, under still
air (the default, `aero.frame=world`) and under the paper's words read literally
(`--set aero.frame=body`), and writes docs/reproduction.md: our figures (median and range over
the seeds) beside the paper's.

    python3 bench/reproduce.py [--orni build/apps/orni] [--seeds 1,2,3,4,5] [--runs runs/repro]
                               [--frames world,body] [--jobs 2] [--threads 1] [--report-only]
    python3 bench/reproduce.py --sensitivity [--orni ...]   # the sensitivity figure's runs

Runs go to RUNS/FRAME/PRESET-sSEED. A run already finished there (best.json) is reused; an
interrupted one (run.db only) is resumed. Each run is one `orni evolve` process under
`nice -n NICE` with `--threads THREADS` (a run's result does not depend on its thread count);
--jobs of them at once, the cheap cable runs first. --report-only runs nothing and reports
what is finished (the doc then says which runs it holds).

docs/reproduction.md is generated down to the line `<!-- end of generated part -->`; what
follows that line is hand-written discussion and is kept as it is.

The sensitivity study (--sensitivity) evolves short runs with one open value at 0.5x, 1x and
2x (SENSITIVITY below), writes RUNS/sensitivity/sensitivity.csv and draws
docs/figures/sensitivity.svg/.png with build/bench/cost_growth --plot-sensitivity.
Standard library only.
"""
import argparse
import concurrent.futures
import csv
import json
import math
import os
import statistics
import subprocess
import sys
import time

PRESETS = ["cable-sine", "cable-bezier", "direct-sine"]  # cheapest first
DOC_ORDER = ["direct-sine", "cable-sine", "cable-bezier"]
FRAMES = {"world": [], "body": ["--set", "aero.frame=body"]}
GENERATED_END = "<!-- end of generated part -->"

# The paper's figures (section 3): None where it gives none. Goal of issue 13: within a factor
# of 2, and the first positive flight within +-50 % of the paper's generation.
PAPER = {
    "direct-sine": {"first_positive": 0, "converged": 200, "max_lift": 8.0, "max_up": 11.0,
                    "freq": None, "peak_speed": None, "wall": "7 h"},
    "cable-sine": {"first_positive": 40, "converged": 80, "max_lift": None, "max_up": None,
                   "freq": 16.0, "peak_input": 50.0, "wall": "18 h"},
    "cable-bezier": {"first_positive": 8, "converged": 73, "max_lift": 190.0, "max_up": 12.0,
                     "freq": 6.0, "peak_speed": 8.0, "wall": "-"},
}
FIGURES = [  # key, label, format
    ("first_positive", "first generation with positive flight", "%d"),
    ("converged", "converged generation", "%d"),
    ("final_best", "final best (m)", "%.3g"),
    ("max_lift", "max lift (N)", "%.3g"),
    ("max_up", "max up velocity (m/s)", "%.3g"),
    ("freq", "flap frequency (Hz)", "%.3g"),
    ("peak_speed", "max actuator velocity, measured (rad/s or m/s)", "%.3g"),
    ("peak_input", "max actuator velocity, commanded (rad/s or m/s)", "%.3g"),
    ("top_speed", "largest vertical body speed of the best, m/s (explosion: centre of mass at 100)",
     "%.3g"),
    ("wall", "evaluation time (s, one thread)", "%.0f"),
]

# Sensitivity: the open values surveyed, per preset: (name, the --set keys changed together).
# Each run's best flier (still air) is re-flown with the value at 0.5x and 2x of its default;
# the three that move the median height gained most are drawn. Settings the paper gives
# (masses, wing size, force ratings, dt, flight time, 100 m/s and 20 rad/s) are not surveyed,
# nor GA settings (a re-flight cannot show them).
SENSITIVITY = {
    "direct-sine": [
        ("wing.mass_kg", ["wing.mass_kg"]),
        ("aero.drag_coefficient", ["aero.drag_coefficient"]),
        ("pattern.amplitude_max", ["pattern.amplitude_max"]),
        ("pattern.freq_max_hz", ["pattern.freq_max_hz"]),
        ("direct.max_torque_Nm", ["direct.max_torque_Nm"]),
        ("body.width_m", ["body.width_m"]),
    ],
    "cable-sine": [
        ("wing.mass_kg", ["wing.mass_kg"]),
        ("aero.drag_coefficient", ["aero.drag_coefficient"]),
        ("pattern.amplitude_max", ["pattern.amplitude_max"]),
        ("pattern.freq_max_hz", ["pattern.freq_max_hz"]),
        ("strut base height", ["cable.actuator1.base_h_m", "cable.actuator2.base_h_m"]),
        ("strut wing point out", ["cable.actuator1.wing_s_m", "cable.actuator2.wing_s_m"]),
    ],
    "cable-bezier": [
        ("wing.mass_kg", ["wing.mass_kg"]),
        ("aero.drag_coefficient", ["aero.drag_coefficient"]),
        ("pattern.velocity_max", ["pattern.velocity_max"]),
        ("pattern.period_min_s", ["pattern.period_min_s"]),
        ("strut base height", ["cable.actuator1.base_h_m", "cable.actuator2.base_h_m"]),
        ("strut wing point out", ["cable.actuator1.wing_s_m", "cable.actuator2.wing_s_m"]),
    ],
}
SENS_FACTORS = [0.5, 2.0]
SENS_DRAWN = 3


def run_dir(root, frame, preset, seed):
    return os.path.join(root, frame, f"{preset}-s{seed}")


def evolve(a, out, extra):
    """One orni evolve, resumed if its journal exists; returns the wall seconds it took."""
    db = os.path.join(out, "run.db")
    if os.path.exists(os.path.join(out, "best.json")):
        return 0.0
    if os.path.exists(db):
        cmd = [a.orni, "evolve", "--resume", db]
    else:
        cmd = [a.orni, "evolve", "--out", out] + extra
    cmd = ["nice", "-n", str(a.nice)] + cmd + ["--threads", str(a.threads)]
    os.makedirs(os.path.dirname(out), exist_ok=True)
    print("+", " ".join(cmd), flush=True)
    t0 = time.time()
    with open(out + ".log", "a") as log:
        subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT)
    return time.time() - t0


def run_all(a, frames, seeds):
    jobs = []
    # The default's cable runs (minutes each) first, then seed by seed the default's direct
    # run (ten times as long) and the literal reading's three, so a set cut short holds
    # seeds 1..k of every preset under both readings.
    order = [(frames[0], p, s) for p in PRESETS[:2] for s in seeds]
    order += [(f, p, s) for s in seeds for f in frames for p in PRESETS
              if f != frames[0] or p == PRESETS[2]]
    if a.only:  # an explicit list, in its order: FRAME:PRESET:SEED,...
        order = [(f, p, int(s)) for f, p, s in (item.split(":") for item in a.only.split(","))]
    for frame, preset, seed in order:
        if preset in a.presets:
            out = run_dir(a.runs, frame, preset, seed)
            extra = ["--preset", preset, "--seed", str(seed)] + FRAMES[frame]
            jobs.append((out, extra))
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as pool:
        futures = {pool.submit(evolve, a, out, extra): out for out, extra in jobs}
        for f in concurrent.futures.as_completed(futures):
            print(f"done {futures[f]} in {f.result():.0f} s", flush=True)


def bezier_peak(points):
    """Largest |B(u)| of a degree-9 Bezier velocity curve (its closed control polygon)."""
    n = len(points) - 1
    binom = [1]
    for k in range(n):
        binom.append(binom[-1] * (n - k) // (k + 1))
    peak = 0.0
    for i in range(1001):
        u = i / 1000
        b = sum(binom[k] * u ** k * (1 - u) ** (n - k) * points[k] for k in range(n + 1))
        peak = max(peak, abs(b))
    return peak


def trace_speeds(path):
    """(largest |body_vz|, mean body_vz over the last second) of a trace.csv, or Nones."""
    if not os.path.exists(path):
        return None, None
    t, vz = [], []
    with open(path) as f:
        for r in csv.DictReader(f):
            t.append(float(r["t_s"]))
            vz.append(float(r["body_vz_mps"]))
    if not t:
        return None, None
    tail = [v for s, v in zip(t, vz) if s >= t[-1] - 1.0]
    return max(abs(v) for v in vz), sum(tail) / len(tail)


def analyse(out):
    with open(os.path.join(out, "generations.csv")) as f:
        rows = list(csv.DictReader(f))
    best = [float(r["best"]) for r in rows]
    first_positive = next((int(r["generation"]) for r in rows if float(r["best"]) > 0), None)
    lo, hi = best[0], best[-1]
    converged = next(int(r["generation"]) for r, b in zip(rows, best)
                     if b >= hi - 0.05 * (hi - lo))
    with open(os.path.join(out, "best.json")) as f:
        b = json.load(f)
    m = b.get("metrics", {})
    d = b.get("decoded", {})
    chans = d.get("channels", [])
    if d.get("kind") == "bezier":
        peak_input = max(bezier_peak(c["control_points"]) for c in chans)
    else:
        peak_input = max(abs(c.get("amplitude", 0.0)) for c in chans) if chans else None
    top, end = trace_speeds(os.path.join(out, "trace.csv"))
    return {
        "first_positive": first_positive, "converged": converged, "final_best": hi,
        "max_lift": m.get("max_lift_N"), "max_up": m.get("max_up_velocity_mps"),
        "freq": m.get("flap_frequency_hz"),
        "peak_speed": m.get("peak_actuator_speed_mps", m.get("peak_actuator_speed_radps")),
        "peak_input": peak_input, "top_speed": top, "end_vz": end,
        "limit": float(b.get("settings", {}).get("flight.max_speed_mps", "nan")),
        "actuator_J": m.get("actuator_work_J"), "aero_J": m.get("aero_work_J"),
        "outcome": b.get("outcome"),
        "wall": sum(float(r["wall_s"]) for r in rows), "generations": len(rows) - 1,
    }


def fmt(v, spec="%.3g"):
    if v is None:
        return "-"
    return spec % v if isinstance(v, (int, float)) else str(v)


def summary(values, spec):
    """median [min-max] of the non-None values, e.g. '8.1 [6.2-9.9] (5)'; '-' when none."""
    vs = [v for v in values if v is not None]
    if not vs:
        return "-"
    med = statistics.median(vs)
    spec_med = "%.3g" if spec == "%d" and med != int(med) else spec
    text = fmt(med, spec_med)
    if len(vs) > 1:
        text += f" [{fmt(min(vs), spec)}–{fmt(max(vs), spec)}]"
    if len(vs) < len(values):
        text += f" ({len(values) - len(vs)} never)"
    return text


def verdict(key, paper, values):
    """Whether the median meets the issue's goal against the paper's figure."""
    vs = [v for v in values if v is not None]
    if paper is None:
        return ""
    if not vs:
        return "missed (never)"
    med = statistics.median(vs)
    if key == "first_positive":
        ok = med == 0 if paper == 0 else abs(med - paper) <= 0.5 * paper
        return "met" if ok else f"missed ({med / paper:.3g}x)" if paper else "missed"
    ratio = med / paper
    return "met" if 0.5 <= ratio <= 2 else f"missed ({ratio:.3g}x)"


def finished(root, frames, presets, seeds):
    done = {}
    for frame in frames:
        for preset in presets:
            for seed in seeds:
                out = run_dir(root, frame, preset, seed)
                if os.path.exists(os.path.join(out, "best.json")):
                    done[(frame, preset, seed)] = analyse(out)
    return done


def comparison_table(preset, done, frames, seeds):
    head = "| figure | paper |"
    rule = "|---|---|"
    for frame in frames:
        head += f" {frame}: median [range] | {frame}: goal |"
        rule += "---|---|"
    lines = [head, rule]
    paper = PAPER[preset]
    for key, label, spec in FIGURES:
        p = paper.get(key)
        shown = paper["wall"] if key == "wall" else fmt(p, spec)
        row = f"| {label} | {shown} |"
        for frame in frames:
            vals = [done[(frame, preset, s)][key] for s in seeds if (frame, preset, s) in done]
            row += f" {summary(vals, spec) if vals else 'no run'} |"
            row += f" {verdict(key, p, vals) if vals and key != 'wall' else ''} |"
        lines.append(row)
    return lines


def per_run_table(done, frame, presets, seeds):
    lines = ["| preset | seed | first positive | converged | final best (m) | max lift (N) | "
             "max up (m/s) | up speed, last 1 s (m/s) | flap (Hz) | actuator speed measured / "
             "commanded | actuator work (J) | air work (J) | eval time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for preset in presets:
        for seed in seeds:
            r = done.get((frame, preset, seed))
            if r is None:
                continue
            lines.append(
                f"| {preset} | {seed} | {fmt(r['first_positive'])} | {r['converged']} | "
                f"{fmt(r['final_best'])} | {fmt(r['max_lift'])} | {fmt(r['max_up'])} | "
                f"{fmt(r['end_vz'])} | {fmt(r['freq'])} | {fmt(r['peak_speed'])} / "
                f"{fmt(r['peak_input'])} | {fmt(r['actuator_J'])} | {fmt(r['aero_J'])} | "
                f"{r['wall']:.0f} |")
    return lines


SENSITIVITY_TEXT = """Each still-air run's best flier re-flown (`orni simulate --genome best.json
--set ...`) with one open value at half and at double its default, the others as chosen: how
much the evolved flier depends on that value. A re-flight, not a new evolution: the GA would
adapt to the changed value, so a change away from 1x mostly costs height, and a flier that
tips over explodes (height 0 in the medians). Ranked by the largest relative change of the
median max lift (the lift up to an explosion counts); the three that move it most are drawn,
per preset: `docs/figures/sensitivity_<preset>.svg/.png` (data: `docs/figures/sensitivity.csv`).
Compute: 13 flights per best (1 + 6 values x 2), 195 flights for 15 bests, a minute or two on
one core."""


DEFINITIONS = """## Definitions

- *First generation with positive flight*: the first generation whose best individual ends
  above its start (0: the random population already flies). *Converged*: the first generation
  whose best is within 5 % (of the run's whole improvement) of the final best.
- *Max lift, max up velocity, flap frequency*: the metrics of the run's best individual
  (`best.json`: `max_lift_N`, `max_up_velocity_mps`, `flap_frequency_hz`).
- *Max actuator velocity, measured*: `peak_actuator_speed_radps` (direct, wing 0's hinges) or
  `peak_actuator_speed_mps` (cable, wing 0's struts), as flown. *Commanded*: the pattern's
  largest velocity command (a sine's largest amplitude; a Bezier curve's largest |B(u)|). The
  paper's 50 m/s for cable-sine is its "maximum input velocity", so it compares with the
  commanded figure; its 8 m/s for cable-Bezier with either.
- *Largest centre-of-mass speed*: the best flier's largest |vertical body speed| in its
  `trace.csv`, against the explosion limit `flight.max_speed_mps` (100 m/s). *Up speed, last
  1 s*: its mean vertical speed over the flight's last second (a steady climb has it equal to
  the max up velocity).
- *Goal* (issue 13): the median within a factor of 2 of the paper's figure, the first positive
  flight within ±50 % of the paper's generation (direct: in the random population). "missed
  (0.3x)" gives the median over the paper's figure.
- *Evaluation time*: `wall_s` summed over the generations, one evaluation thread under
  `nice -n 10`, on a 2-core machine shared with other builds: an upper bound, not a benchmark.
"""


def report(a, frames, seeds):
    presets = [p for p in DOC_ORDER if p in a.presets]
    done = finished(a.runs, frames, presets, seeds)
    total = len(frames) * len(presets) * len(seeds)
    held = []
    for frame in frames:
        for preset in presets:
            got = [s for s in seeds if (frame, preset, s) in done]
            held.append(f"{preset} under `aero.frame={frame}`: seeds "
                        f"{', '.join(map(str, got)) if got else 'none'}")
    lines = ["# Reproduction of the paper's experiments", "",
             f"Generated by `python3 bench/reproduce.py` from the runs in `{a.runs}/` "
             f"({time.strftime('%Y-%m-%d', time.gmtime())}): each preset at the paper's "
             "population (100) and generation count (direct-sine 200, cable-sine 80, "
             "cable-bezier 73), seeds " + ", ".join(map(str, seeds)) + ", under still air "
             "(`aero.frame=world`, the default) and under the paper's words read literally "
             "(`--set aero.frame=body`, the body's own motion meets no air). "
             f"This doc holds {len(done)} of the {total} runs:", ""]
    lines += [f"- {h}" for h in held] + [""]
    if len(done) < total:
        lines += ["The runs missing here had not finished when this was generated; run the "
                  "same command to complete the set (finished runs are reused, an unfinished "
                  "one resumes from its journal) and the tables follow.", ""]
    for preset in presets:
        lines += [f"## {preset}", ""] + comparison_table(preset, done, frames, seeds) + [""]
    for frame in frames:
        lines += [f"## Every run, `aero.frame={frame}`", ""]
        lines += per_run_table(done, frame, presets, seeds) + [""]
    survey = os.path.join(a.runs, "sensitivity", "survey.md")
    if os.path.exists(survey):
        lines += ["## Sensitivity to the open values (`bench/reproduce.py --sensitivity`)", "",
                  SENSITIVITY_TEXT, ""]
        with open(survey) as f:
            lines += [f.read()]
        for preset in presets:
            png = os.path.join(a.figures, f"sensitivity_{preset}.png")
            if os.path.exists(png):
                rel = os.path.relpath(png, os.path.dirname(os.path.abspath(a.doc)))
                lines += [f"![{preset}: max lift against each open value]({rel})", ""]
    lines += [DEFINITIONS, GENERATED_END]
    tail = ""
    if os.path.exists(a.doc):
        with open(a.doc) as f:
            old = f.read()
        if GENERATED_END in old:
            tail = old.split(GENERATED_END, 1)[1]
    with open(a.doc, "w") as f:
        f.write("\n".join(lines) + (tail if tail else "\n"))
    print("\n".join(lines))
    return 0


def fly(a, preset, genome, sets):
    cmd = ["nice", "-n", str(a.nice), a.orni, "simulate", "--preset", preset, "--genome", genome,
           "--json"]
    for kv in sets:
        cmd += ["--set", kv]
    out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
    r = json.loads(out)
    return r["fitness"], r["outcome"], r["max_lift_N"]


def default_settings(a, preset):
    out = subprocess.run([a.orni, "presets", "show", preset], check=True, stdout=subprocess.PIPE,
                         text=True).stdout
    values = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2:
            values[parts[0]] = parts[1]
    return values


def sensitivity(a):
    """Re-flies each finished still-air best with one open value at 0.5x and 2x; writes
    RUNS/sensitivity/sensitivity_all.csv (every flight) and sensitivity.csv (the three most
    influential per preset), draws them, and prints the survey as a markdown table."""
    root = os.path.join(a.runs, "sensitivity")
    os.makedirs(root, exist_ok=True)
    rows, table = [], []
    for preset in [p for p in DOC_ORDER if p in a.presets]:
        seeds = [s for s in range(1, 100)
                 if os.path.exists(os.path.join(run_dir(a.runs, "world", preset, s), "best.json"))]
        if not seeds:
            continue
        defaults = default_settings(a, preset)
        genomes = {s: os.path.join(run_dir(a.runs, "world", preset, s), "best.json")
                   for s in seeds}
        base = {s: fly(a, preset, g, []) for s, g in genomes.items()}
        ranked = []
        for name, keys in SENSITIVITY[preset]:
            flights = {1.0: base}
            for factor in SENS_FACTORS:
                sets = [f"{k}={float(defaults[k]) * factor:.6g}" for k in keys]
                flights[factor] = {s: fly(a, preset, g, sets) for s, g in genomes.items()}
            med = {f: statistics.median(r[0] for r in v.values()) for f, v in flights.items()}
            lift = {f: statistics.median(r[2] for r in v.values()) for f, v in flights.items()}
            # Ranked by the largest relative change of the median max lift (a force, and the
            # figure compared with the paper's; the height is often all or nothing, as a
            # re-flown flier that tips over explodes).
            spread = max(abs(math.log2(lift[f] / lift[1.0])) for f in SENS_FACTORS)
            ranked.append((spread, name, keys, flights, med, lift))
        ranked.sort(key=lambda r: -r[0])
        for i, (spread, name, keys, flights, med, lift) in enumerate(ranked):
            for f in sorted(flights):
                for s, (fit, outcome, max_lift) in sorted(flights[f].items()):
                    rows.append((preset, name, f, s, fit, outcome, i < SENS_DRAWN, max_lift))
            exploded = {f: sum(r[1] != "completed" for r in v.values())
                        for f, v in flights.items()}
            table.append(f"| {preset} ({len(seeds)}) | {name} "
                         f"({', '.join(defaults[k] for k in keys)}) | "
                         + " | ".join(f"{med[f]:.3g}" + (f" ({exploded[f]} exploded)"
                                                         if exploded[f] else "")
                                      for f in [0.5, 1.0, 2.0])
                         + " | " + " / ".join(f"{lift[f]:.3g}" for f in [0.5, 1.0, 2.0])
                         + f" | {2 ** spread:.2f}x"
                         + f" | {'drawn' if i < SENS_DRAWN else ''} |")
    with open(os.path.join(root, "sensitivity_all.csv"), "w") as f:
        f.write("preset,setting,factor,seed,fitness_m,outcome,max_lift_N\n")
        for r in rows:
            f.write(f"{r[0]},{r[1]},{r[2]},{r[3]},{r[4]:.9g},{r[5]},{r[7]:.9g}\n")
    drawn = os.path.join(a.figures, "sensitivity.csv")
    with open(drawn, "w") as f:
        f.write("preset,setting,factor,seed,max_lift_N\n")
        for r in rows:
            if r[6]:
                f.write(f"{r[0]},{r[1]},{r[2]},{r[3]},{r[7]:.9g}\n")
    plotter = a.plotter or os.path.join(os.path.dirname(a.orni), "..", "bench", "cost_growth")
    subprocess.run([plotter, "--plot-sensitivity", drawn, "--out", a.figures], check=True,
                   stdout=subprocess.DEVNULL)
    lines = ["| preset (bests re-flown) | open value (default) | median height gained at 0.5x (m) | at 1x | at 2x | "
             "median max lift at 0.5x / 1x / 2x (N) | largest change of the max lift | |",
             "|---|---|---|---|---|---|---|---|"] + table
    with open(os.path.join(root, "survey.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orni", default="build/apps/orni")
    ap.add_argument("--runs", default="runs/repro")
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--presets", default=",".join(DOC_ORDER))
    ap.add_argument("--frames", default="world,body")
    ap.add_argument("--jobs", type=int, default=2, help="orni processes at once")
    ap.add_argument("--threads", type=int, default=1, help="--threads of each orni process")
    ap.add_argument("--nice", type=int, default=10)
    ap.add_argument("--doc", default="docs/reproduction.md")
    ap.add_argument("--only", default="",
                    help="run just these, in this order: FRAME:PRESET:SEED,... (e.g. to fill in "
                         "beside runs already going)")
    ap.add_argument("--report-only", action="store_true", help="run nothing, report what is done")
    ap.add_argument("--sensitivity", action="store_true", help="run the sensitivity study")
    ap.add_argument("--plotter", default=None, help="default: build/bench/cost_growth")
    ap.add_argument("--figures", default="docs/figures")
    a = ap.parse_args()
    a.presets = a.presets.split(",")
    seeds = [int(s) for s in a.seeds.split(",")]
    frames = a.frames.split(",")
    for frame in frames:
        if frame not in FRAMES:
            sys.exit(f"reproduce.py: unknown frame '{frame}' (world or body)")
    if a.sensitivity:
        return sensitivity(a)
    if not a.report_only:
        run_all(a, frames, seeds)
    return report(a, frames, seeds)


if __name__ == "__main__":
    sys.exit(main())
