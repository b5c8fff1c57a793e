#!/usr/bin/env python3
"""Per-model cost table from bench_sim (docs/performance.md).

Runs bench_sim with repetitions and reports, from the median aggregates, per model:
evaluate and bare-step microseconds per step, overhead % = (evaluate / bare - 1) * 100, the
same overhead from BM_Paired (evaluate and bare runs alternated, robust to a drifting machine),
our per-step work alone (BM_StepWork) relative to the bare step, and steps per second; then
the cost ratios between the models per simulated second (every preset steps at 2 ms).

  python3 bench/overhead.py build/bench/bench_sim [--repetitions N] [--json saved.json]

--json reads a saved `--benchmark_format=json` output instead of running the binary.
"""
import argparse
import json
import subprocess
import sys

TARGET_PCT = 15.0
FRAME_BUDGET_PCT = 5.0


def run(binary, repetitions):
    cmd = [binary, "--benchmark_format=json",
           f"--benchmark_repetitions={repetitions}",
           "--benchmark_report_aggregates_only=true",
           # Repetitions of different benchmarks interleaved in random order, so a burst of
           # load on a shared machine hits the evaluate and bare runs of a model alike.
           "--benchmark_enable_random_interleaving=true",
           "--benchmark_filter=BM_(Evaluate|BareStep|Paired|StepWork|Build|FramePaired|"
           "StepWorkFrame)/"]
    out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
    return json.loads(out)


def medians(data):
    """{(family, model): run} for the median aggregates (or plain runs without repetitions)."""
    result = {}
    for b in data["benchmarks"]:
        if b.get("error_occurred"):
            continue
        agg = b.get("aggregate_name")
        if agg not in (None, "median"):
            continue
        family, _, model = b["run_name"].partition("/")
        result[(family, model)] = b
    return result


def us_per_step(b):
    return 1e6 / b["steps_per_s"]


def frame_table(m):
    """Still air against the body-relative drag, per preset (medians of the repetitions)."""
    presets = sorted({model for (family, model) in m if family == "BM_FramePaired"})
    if not presets:
        return
    print(f"# still air (aero.frame=world) against aero.frame=body, per step; budget "
          f"+{FRAME_BUDGET_PCT:.0f} %")
    print("| preset | flight world us/step | flight body us/step | flight world/body | "
          "work world us/step | work body us/step | drag's own cost, % of a step | pattern |")
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    for preset in presets:
        fp = m[("BM_FramePaired", preset)]
        sw = m.get(("BM_StepWorkFrame", preset))
        own = "-"
        if sw:
            own = f"{(sw['world_us_per_step'] - sw['body_us_per_step']) / fp['body_us_per_step'] * 100:+.1f}"
        print(f"| {preset} | {fp['world_us_per_step']:.2f} | {fp['body_us_per_step']:.2f} | "
              f"{fp['world_over_body_pct']:+.1f} % | "
              f"{sw['world_us_per_step'] if sw else float('nan'):.3f} | "
              f"{sw['body_us_per_step'] if sw else float('nan'):.3f} | {own} | "
              f"{fp.get('label', '')} |")
    print()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binary", nargs="?", default="build/bench/bench_sim")
    ap.add_argument("--repetitions", type=int, default=5)
    ap.add_argument("--json", help="read this saved JSON output instead of running")
    args = ap.parse_args()

    if args.json:
        with open(args.json) as f:
            data = json.load(f)
    else:
        data = run(args.binary, args.repetitions)
    m = medians(data)
    order = ["direct", "direct_blade_element", "cable", "cable_literal"]
    frame_table(m)
    models = sorted({model for (family, model) in m if family == "BM_Evaluate"},
                    key=lambda x: (order.index(x) if x in order else len(order), x))

    ctx = data.get("context", {})
    print(f"# {ctx.get('date', '')}  {ctx.get('num_cpus', '?')} cpus  "
          f"{ctx.get('mhz_per_cpu', '?')} MHz  load {ctx.get('load_avg', '')}")
    print("# medians of the repetitions; CPU time")
    hdr = ("model", "eval us/step", "bare us/step", "overhead %", "paired %", "work us/step",
           "work/bare %", "eval steps/s", "build us", "pattern")
    rows = []
    cost = {}
    for model in models:
        ev = m[("BM_Evaluate", model)]
        bare = m.get(("BM_BareStep", model))
        work = m.get(("BM_StepWork", model))
        paired = m.get(("BM_Paired", model))
        build = m.get(("BM_Build", model))
        e = us_per_step(ev)
        cost[model] = e
        b = us_per_step(bare) if bare else float("nan")
        w = us_per_step(work) if work else float("nan")
        rows.append((model, f"{e:.2f}", f"{b:.2f}", f"{(e / b - 1) * 100:+.1f}",
                     f"{paired['overhead_pct']:+.1f}" if paired else "-", f"{w:.2f}",
                     f"{w / b * 100:.1f}", f"{ev['steps_per_s']:.0f}",
                     f"{build['cpu_time']:.1f}" if build else "-",
                     ev.get("label", "")))
    widths = [max(len(str(r[i])) for r in rows + [hdr]) for i in range(len(hdr))]
    for r in [hdr] + rows:
        print("  ".join(str(c).rjust(widths[i]) if i not in (0, 9) else str(c).ljust(widths[i])
                        for i, c in enumerate(r)))

    over = [r[0] for r in rows if float(r[3]) > TARGET_PCT or
            (r[4] != "-" and float(r[4]) > TARGET_PCT)]
    print(f"# target: overhead <= {TARGET_PCT:.0f} %; over it: {', '.join(over) or 'none'}")
    if "direct" in cost and "cable" in cost:
        print(f"# cable / direct cost per simulated second: {cost['cable'] / cost['direct']:.2f}x"
              " (target <= 2x)")
    if "cable" in cost and "cable_literal" in cost:
        print(f"# cable_literal / cable cost per simulated second: "
              f"{cost['cable_literal'] / cost['cable']:.1f}x")
    if "direct" in cost and "direct_blade_element" in cost:
        print(f"# direct blade_element / paper aero: "
              f"{cost['direct_blade_element'] / cost['direct']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
