#!/usr/bin/python3
"""End to end: `orni evolve --backend rig` against `orni rig-sim` over a pty, as an operator
would run them, both as separate processes.

  1. A small run completes; every individual has a result, no individual has two scored
     trials, and no table_data frame on the wire (the rig-sim's candump log) carries a pulse
     outside the limits file's range, whatever the genomes asked for (refuse policy).
  2. The simulated rig is SIGKILLed mid-trial (while running), its stale pty symlink removed (as
     an operator must: rig-sim refuses a stale one) and the same rig (rig.id=1) restarted on the
     same path: the host reconnects, the interrupted trial is journaled as aborted and run again,
     and the run completes with no trial lost or counted twice.
  3. A stuck load cell pauses the run (exit 3, a clear message); an over-force trip pauses it,
     and on --resume the same genome trips again and is scored failed with the reason.

The rig-sim runs 2x faster than real time, with the host's timeouts scaled to match
(--speed 2 / --time-scale 2): the firmware sees 50 ms heartbeats and its 250 ms watchdog in its
own time.

  /usr/bin/python3 rig_evolve_e2e.py --orni build/apps/orni --workdir DIR
"""
import argparse
import os
import queue
import re
import shutil
import signal
import sqlite3
import struct
import subprocess
import sys
import threading
import time
import zlib

SPEED = "2"
LIMITS = [(1150, 1850, 1500, 4800)] * 3


def fail(text):
    print("FAIL:", text)
    sys.exit(1)


def write_limits(path, rig_id=1):
    crc = zlib.crc32(b"".join(struct.pack("<iiii", *l) for l in LIMITS))
    out = ["[rig]", f"id = {rig_id}", "tick_us = 1000", 'calibrated_utc = "2026-12-14T00:00:00Z"',
           "limits_crc32 = 0x%08X" % crc]
    for l in LIMITS:
        out += ["", "[[channel]]", f"min_pulse_us = {l[0]}", f"max_pulse_us = {l[1]}",
                f"rest_pulse_us = {l[2]}", f"max_speed_us_per_s = {l[3]}", "margin_us = 30.0",
                "speed_fraction = 0.8", 'min_found_by = "force"', 'max_found_by = "force"',
                "end_min_us = 1120", "end_max_us = 1880", "measured_speed_us_per_s = 6000.0"]
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


class RigSim:
    def __init__(self, orni, workdir, name, extra=()):
        self.pty = os.path.join(workdir, "rig.pty")
        self.log = os.path.join(workdir, name + ".candump")
        self.proc = subprocess.Popen(
            [orni, "rig-sim", "--link", "pty", "--pty-link", self.pty, "--speed", SPEED,
             "--log", self.log, "--rig", "rig.id=1", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
        self.lines = []
        # A reader thread: wait_for keeps its deadline even when the rig-sim prints nothing.
        self.queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.wait_for(r"rig-sim: connect with ", 10)

    def _read(self):
        for line in self.proc.stdout:
            self.queue.put(line)
        self.queue.put(None)

    def wait_for(self, pattern, timeout, count=1):
        deadline = time.monotonic() + timeout
        seen = 0
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                line = self.queue.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line.rstrip())
            if re.search(pattern, line):
                seen += 1
                if seen >= count:
                    return
        fail(f"rig-sim never printed {pattern!r} x{count} in {timeout} s: "
             + " | ".join(self.lines[-10:]))

    def kill(self):
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()
        # Killed, it could not remove its --pty-link; a new rig-sim refuses a stale link, so the
        # operator removes it (knowing the restarted rig is the same rig: rig.id=1, the limits
        # file's).
        os.unlink(self.pty)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def evolve_args(orni, workdir, out, policy="refuse", extra=()):
    return [orni, "evolve", "--backend", "rig", "--link",
            f"serial:{os.path.join(workdir, 'rig.pty')}@1000000",
            "--limits", os.path.join(workdir, "limits.toml"), "--time-scale", SPEED,
            "--table-policy", policy, "--population", "6", "--generations", "3",
            "--set", "pattern.freq_min_hz=2", "--set", "pattern.freq_max_hz=5",
            "--set", "pattern.amplitude_max=6", "--out", out, *extra]


def check_journal(db):
    con = sqlite3.connect(db)
    missing = con.execute(
        "SELECT COUNT(*) FROM individuals i JOIN generations g ON g.generation = i.generation "
        "WHERE g.complete = 1 AND i.fitness IS NULL").fetchone()[0]
    if missing:
        fail(f"{missing} individuals of complete generations have no result")
    twice = con.execute("SELECT individual, COUNT(*) FROM trials WHERE outcome = 'scored' "
                        "GROUP BY individual HAVING COUNT(*) > 1").fetchall()
    if twice:
        fail(f"individuals scored by two trials: {twice}")
    outcomes = dict(con.execute("SELECT outcome, COUNT(*) FROM trials GROUP BY outcome").fetchall())
    # Every scored result comes from exactly one scored trial.
    unmatched = con.execute(
        "SELECT COUNT(*) FROM individuals i WHERE i.outcome = 'scored' AND i.inherited = 0 AND "
        "NOT EXISTS (SELECT 1 FROM trials t WHERE t.individual = i.id AND t.outcome = 'scored')"
    ).fetchone()[0]
    if unmatched:
        fail(f"{unmatched} scored individuals have no scored trial")
    return con, outcomes


def table_pulses_within_limits(candump):
    bad = []
    with open(candump) as f:
        for line in f:
            m = re.match(r"\(\S+\) \S+ 310#([0-9A-F]{16})", line)
            if not m:
                continue
            data = bytes.fromhex(m.group(1))
            for ch in range(3):
                p = struct.unpack_from("<H", data, 2 + 2 * ch)[0]
                if not LIMITS[ch][0] <= p <= LIMITS[ch][1]:
                    bad.append((ch, p))
    return bad


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orni", required=True)
    ap.add_argument("--workdir", required=True)
    args = ap.parse_args()
    shutil.rmtree(args.workdir, ignore_errors=True)
    os.makedirs(args.workdir)
    write_limits(os.path.join(args.workdir, "limits.toml"))
    orni, wd = args.orni, args.workdir

    # 1 + 2: a run with the rig killed and restarted mid-trial.
    rig = RigSim(orni, wd, "first")
    out = os.path.join(wd, "run")
    ev = subprocess.Popen(evolve_args(orni, wd, out), stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)
    rig.wait_for(r"-> running", 60, count=3)  # the third trial is playing now
    rig.kill()
    time.sleep(0.3)
    rig2 = RigSim(orni, wd, "second")
    try:
        text, _ = ev.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        ev.kill()
        fail("the run did not finish within 240 s after the rig restart")
    rig2.stop()
    if ev.returncode != 0:
        fail(f"orni evolve exited {ev.returncode}:\n{text}")
    if "reconnecting" not in text:
        fail("the host never reconnected:\n" + text)
    con, outcomes = check_journal(os.path.join(out, "run.db"))
    if outcomes.get("aborted", 0) < 1:
        fail(f"no aborted trial journaled for the killed one: {outcomes}")
    aborted_ids = [r[0] for r in con.execute("SELECT individual FROM trials WHERE outcome = 'aborted'")]
    for i in aborted_ids:
        again = con.execute("SELECT COUNT(*) FROM trials WHERE individual = ? AND outcome = 'scored'",
                            (i,)).fetchone()[0]
        if again != 1:
            fail(f"individual {i}: aborted, then {again} scored trials (want exactly 1)")
    bad = table_pulses_within_limits(rig.log) + table_pulses_within_limits(rig2.log)
    if bad:
        fail(f"table_data frames beyond the limits reached the rig: {bad[:5]}")
    # The reality gap: one row per scored trial, measured beside predicted, and its figure.
    with open(os.path.join(out, "reality_gap.csv")) as f:
        rows = f.read().strip().splitlines()[1:]
    if len(rows) != outcomes.get("scored", 0):
        fail(f"reality_gap.csv has {len(rows)} rows for {outcomes.get('scored', 0)} scored trials")
    for row in rows:
        measured, predicted = float(row.split(",")[3]), float(row.split(",")[5])
        if not (abs(measured) < 5 and abs(predicted) < 5):
            fail(f"reality gap row out of any plausible range: {row}")
    if not os.path.exists(os.path.join(out, "reality_gap.png")):
        fail("no reality_gap.png")
    print(f"kill/restart: trials {outcomes}; {len(aborted_ids)} aborted and run again; "
          f"no table beyond the limits on the wire")

    # 3a: a stuck load cell pauses the run.
    rig = RigSim(orni, wd, "stuck", ["--rig", "faults.stuck_loadcell_at_s=0"])
    r = subprocess.run(evolve_args(orni, wd, os.path.join(wd, "stuck")), capture_output=True,
                       text=True, timeout=120)
    rig.stop()
    if r.returncode != 3 or "run paused: the load cell is stuck" not in r.stderr:
        fail(f"stuck load cell: exit {r.returncode}, stderr:\n{r.stderr}")
    print("stuck load cell: paused:", r.stderr.strip().splitlines()[-1])

    # 3b: over-force pauses; resumed, the same genome trips again and is scored failed.
    hard = ["--rig", "servo0.stop_hi_us=1510", "--rig", "servo0.stop_lo_us=1490",
            "--rig", "servo0.stop_stiffness_N_per_us=2", "--rig", "servo0.stall_force_N=30"]
    rig = RigSim(orni, wd, "force", hard)
    force_out = os.path.join(wd, "force")
    r = subprocess.run(evolve_args(orni, wd, force_out, "scale"), capture_output=True, text=True,
                       timeout=120)
    if r.returncode != 3 or "rig fault over_force on axis z" not in r.stderr:
        rig.stop()
        fail(f"over-force: exit {r.returncode}, stderr:\n{r.stderr}")
    r2 = subprocess.run([orni, "evolve", "--resume", os.path.join(force_out, "run.db")],
                        capture_output=True, text=True, timeout=300)
    rig.stop()
    con = sqlite3.connect(os.path.join(force_out, "run.db"))
    failed = con.execute("SELECT reason FROM individuals WHERE outcome = 'failed'").fetchall()
    if not failed or "over-force again on the same genome" not in failed[0][0]:
        fail(f"over-force on resume: exit {r2.returncode}, failed {failed}, stderr:\n{r2.stderr}")
    # The run went on: the fault the failed genome latched was cleared, so the next genome was
    # tried (and, on this stiff stop, tripped in its turn) rather than refused by a latched fault.
    if "cleared the over-force fault" not in r2.stderr or "latched fault" in r2.stderr:
        fail(f"over-force on resume: the run did not go on past the failed genome:\n{r2.stderr}")
    print("over-force: paused, then scored failed on resume:", failed[0][0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
