#!/usr/bin/python3
"""The live console in a real browser: Debian's chromium, headless, driven by python3-selenium
through chromium-driver, against `orni evolve --backend rig --console 0` on `orni rig-sim`
(separate processes, a pty between them, as an operator runs them).

  1. the page is refused without the token (401) and with a wrong one (403), and loads with it;
  2. the force trace updates while a trial runs (the page's sample count grows while the
     phase shown is one of the player's, and the forces are not all one value);
  3. a flood of malformed WebSocket frames (and oversized messages from the browser itself)
     leaves the rig and the run unharmed: both processes go on, the page keeps streaming, trials
     keep being scored;
  4. Stop ends the trial: the run pauses (exit 3), the journal shows that trial aborted with the
     operator's reason and its individual without a result, and the rig is disarmed.

Every wait is for a condition, bounded by a generous timeout that only a failure reaches.

  /usr/bin/python3 browser_console.py --orni build/apps/orni --workdir DIR
"""
import argparse
import os
import queue
import re
import shutil
import socket
import sqlite3
import struct
import subprocess
import sys
import threading
import time
import zlib

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

# Real time: the heartbeat watchdog (250 ms) keeps its margin while chromium shares the cores.
SPEED = "1"
LIMITS = [(1150, 1850, 1500, 4800)] * 3
PLAYING = ("ramp-in", "steady", "ramp-out")


PROCS = []  # their output goes with a failure


def fail(text):
    print("FAIL:", text)
    for p in PROCS:
        p.drain()
        print(f"--- {p.name}, last lines:\n" + "\n".join(p.lines[-15:]))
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


class Proc:
    """A child process whose merged output is read on a thread, so waits keep their deadline."""

    def __init__(self, args):
        self.name = " ".join(args[:2])
        PROCS.append(self)
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1)
        self.lines = []
        self.queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.queue.put(line)
        self.queue.put(None)

    def wait_for(self, pattern, timeout):
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            try:
                line = self.queue.get(timeout=max(0.01, left)) if left > 0 else None
            except queue.Empty:
                line = None
            if line is None:
                fail(f"never printed {pattern!r} in {timeout} s: " + " | ".join(self.lines[-12:]))
            self.lines.append(line.rstrip())
            m = re.search(pattern, line)
            if m:
                return m

    def drain(self):
        while True:
            try:
                line = self.queue.get_nowait()
            except queue.Empty:
                return
            if line is None:
                return
            self.lines.append(line.rstrip())

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def browser():
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--disable-extensions", "--no-first-run", "--window-size=1280,1000"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(shutil.which("chromedriver") or "/usr/bin/chromedriver"),
                            options=opts)


def ws_upgrade(port, token):
    """A WebSocket connection upgraded with the token, as a raw socket."""
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    s.sendall((f"GET /ws?token={token} HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
               "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
               "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        chunk = s.recv(4096)
        if not chunk:
            fail("the server closed a token-bearing upgrade")
        head += chunk
    if not head.startswith(b"HTTP/1.1 101"):
        fail("upgrade with the token refused: " + head.split(b"\r\n")[0].decode())
    return s


MALFORMED = [b"\x81\x05hello",                        # unmasked (a client must mask)
             b"\x83\x80\x00\x00\x00\x00",             # reserved opcode 3
             b"\x89\xfe\x01\x00\x00\x00\x00\x00",     # a 256-byte ping (control frames <= 125)
             b"\xc1\x80\x00\x00\x00\x00",             # RSV1 without an extension
             b"\x81\xff" + b"\xff" * 8 + b"\x00" * 4]  # a 2^64-1 byte frame


def flood(port, token, n):
    for i in range(n):
        s = ws_upgrade(port, token)
        try:
            s.sendall(MALFORMED[i % len(MALFORMED)])
            while s.recv(4096):  # until the server closes
                pass
        except OSError:
            pass
        finally:
            s.close()


def samples(d):
    return d.execute_script("return window.orni.received;")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--orni", required=True)
    ap.add_argument("--workdir", required=True)
    a = ap.parse_args()
    wd = a.workdir
    shutil.rmtree(wd, ignore_errors=True)
    os.makedirs(wd)
    limits = os.path.join(wd, "limits.toml")
    write_limits(limits)
    pty = os.path.join(wd, "rig.pty")
    out = os.path.join(wd, "run")
    d = browser()  # started first: its start-up is the heaviest moment of the test
    rig = Proc([a.orni, "rig-sim", "--link", "pty", "--pty-link", pty, "--speed", SPEED,
                "--log", os.path.join(wd, "rig.candump"), "--rig", "rig.id=1"])
    ev = None
    try:
        rig.wait_for(r"rig-sim: connect with ", 20)
        ev = Proc([a.orni, "evolve", "--backend", "rig", "--link", f"serial:{pty}@1000000",
                   "--limits", limits, "--time-scale", SPEED, "--population", "6",
                   "--generations", "50", "--set", "pattern.freq_min_hz=2",
                   "--set", "pattern.freq_max_hz=5", "--set", "pattern.amplitude_max=6",
                   "--measure-cycles", "20", "--out", out, "--console", "0"])
        url = ev.wait_for(r"orni: console (http://127\.0\.0\.1:(\d+)/\?token=([0-9a-f]{32}))", 30)
        url, port, token = url.group(1), int(url.group(2)), url.group(3)
        base = f"http://127.0.0.1:{port}/"

        wait = WebDriverWait(d, 90, poll_frequency=0.1)
        # 1. The token.
        d.get(base)
        if "token is missing" not in d.find_element(By.TAG_NAME, "body").text:
            fail("the page without the token was not refused: " + d.page_source[:200])
        d.get(base + "?token=" + "0" * 32)
        if "wrong token" not in d.find_element(By.TAG_NAME, "body").text:
            fail("the page with a wrong token was not refused")
        if d.find_elements(By.ID, "stop"):
            fail("a refused page shows the console")
        d.get(url)
        if d.title != "Orni live console":
            fail("the page did not load with the token: " + d.title)
        wait.until(lambda d: d.find_element(By.ID, "conn").text == "live")

        # 2. The force trace while a trial plays.
        wait.until(lambda d: d.find_element(By.ID, "phase").text in PLAYING)
        n0 = samples(d)
        wait.until(lambda d: samples(d) >= n0 + 200 and
                   d.find_element(By.ID, "phase").text in PLAYING)
        fz = d.execute_script("return window.orni.force[2].slice(-200);")
        if len(set(fz)) < 5:
            fail(f"the force trace does not move: {sorted(set(fz))[:10]}")
        if d.find_element(By.ID, "state").text not in ("running", "armed"):
            fail("the rig state shown is " + d.find_element(By.ID, "state").text)

        # 3. A flood: malformed frames from outside, oversized messages from the page itself.
        scored_before = d.execute_script(
            "return window.orni.trials.filter(t => t.outcome === 'scored').length;")
        d.execute_script("""
            for (let i = 0; i < 20; ++i) {
              const w = new WebSocket('ws://' + location.host + '/ws?token=' + %r);
              w.onopen = () => w.send('x'.repeat(8192));
            }""" % token)
        flood(port, token, 200)
        if rig.proc.poll() is not None or ev.proc.poll() is not None:
            fail("a process died under the flood")
        n1 = samples(d)
        wait.until(lambda d: samples(d) >= n1 + 200)
        wait.until(lambda d: d.execute_script(
            "return window.orni.trials.filter(t => t.outcome === 'scored').length;")
            >= scored_before + 2)
        ev.drain()
        refused = [l for l in ev.lines if "console: refused" in l]
        if not any("malformed WebSocket frame" in l for l in refused):
            fail("the malformed frames were not logged")
        if not any("over 4096 bytes" in l for l in refused):
            fail("the oversized messages were not logged")

        # 4. Stop, mid-trial.
        wait.until(lambda d: d.find_element(By.ID, "phase").text == "steady")
        stopped_individual = int(d.find_element(By.ID, "individual").text)
        d.find_element(By.ID, "stop").click()
        wait.until(lambda d: d.find_element(By.ID, "stop-result").text == "stop requested")
        try:
            code = ev.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            fail("the run did not pause after Stop")
        ev.drain()
        if code != 3:
            fail(f"the run exited {code} after Stop, not 3 (paused): " + " | ".join(ev.lines[-8:]))
        if not any("run paused: stopped by the operator" in l for l in ev.lines):
            fail("no pause line naming the operator: " + " | ".join(ev.lines[-8:]))
        con = sqlite3.connect(os.path.join(out, "run.db"))
        last = con.execute("SELECT individual, outcome, reason FROM trials ORDER BY id DESC "
                           "LIMIT 1").fetchone()
        if last[0] != stopped_individual or last[1] != "aborted" or \
                "stopped by the operator (console Stop): ramped out" not in last[2]:
            fail(f"the journal's last trial is {last}, not individual {stopped_individual} aborted "
                 "by the operator")
        fitness = con.execute("SELECT fitness FROM individuals WHERE id = ?",
                              (stopped_individual,)).fetchone()[0]
        if fitness is not None:
            fail(f"the stopped individual has a result: {fitness}")
        scored = con.execute("SELECT COUNT(*) FROM trials WHERE individual = ? AND outcome = "
                             "'scored'", (stopped_individual,)).fetchone()[0]
        if scored:
            fail("the stopped individual has a scored trial")
        status = con.execute("SELECT value FROM meta WHERE key = 'status'").fetchone()[0]
        if status != "paused":
            fail(f"the journal's status is {status}, not paused")
        # Disarmed: the rig-sim's last state change (it prints each) is to idle.
        deadline = time.monotonic() + 20
        while True:
            rig.drain()
            changes = [l for l in rig.lines if re.search(r"s \w+ -> \w+$", l)]
            if changes and changes[-1].endswith("-> idle"):
                break
            if time.monotonic() > deadline:
                fail("the rig was not left idle: " + " | ".join(changes[-4:]))
            time.sleep(0.05)
        if rig.proc.poll() is not None:
            fail("the rig-sim died")
        print("ok: token refused and accepted, force trace live, flood harmless, Stop aborted "
              f"individual {stopped_individual} unscored and paused the run")
    finally:
        d.quit()
        if ev is not None:
            ev.stop()
        rig.stop()


if __name__ == "__main__":
    main()
