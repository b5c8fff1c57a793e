#!/usr/bin/python3
"""Interop with peers nobody here wrote: python-can's slcan client talks to `orni rig-sim
--link slcan-pty`, with every frame encoded and decoded by canmatrix from protocols/rig.dbc; then
python-can's candump log reader loads the rig's session log and canmatrix decodes every frame.

What it checks, in order:
  1. python-can opens the pty (it sends C, S6, O, O and ignores the replies) and receives status
     frames: state idle, our protocol version.
  2. It sends a heartbeat, enters calibration mode (control op 4, seen as status flag bit 6), and
     sends the whole configuration (config_set ... commit), each answered by a config_value
     read-back with result 0 (ok) and the value sent; then leaves the mode (op 5).
  3. The load-cell stream starts (100 Hz); its force on z is the ornithopter's weight (-0.050 kg * 9.81:
     -490 mN, the simulated cell's true offsets and gain being the configured ones).
  4. SIGINT stops rig-sim with exit 0; the candump log loads with can.CanutilsLogReader, every
     frame decodes with canmatrix, and the log holds our heartbeat and config frames (marked R:
     received by the rig) and the rig's replies (T) in the order they happened.

Run with Debian's python3 (python3-can, python3-canmatrix):
  /usr/bin/python3 python_can_interop.py --orni build/apps/orni --dbc protocols/rig.dbc --workdir DIR
"""
import argparse
import logging
import os
import re
import signal
import subprocess
import sys
import time

logging.basicConfig(level=logging.ERROR)  # canmatrix logs missing optional formats at import

import can  # noqa: E402
import canmatrix  # noqa: E402
import canmatrix.formats  # noqa: E402

PROTOCOL_VERSION = 1


def fail(text):
    print("FAIL:", text)
    sys.exit(1)


class Dbc:
    def __init__(self, path):
        self.db = canmatrix.formats.loadp_flat(path)
        if self.db is None:
            fail(f"canmatrix cannot load {path}")
        self.by_name = {f.name: f for f in self.db.frames}

    def encode(self, name, **values):
        fr = self.by_name[name]
        return can.Message(arbitration_id=fr.arbitration_id.id, is_extended_id=False,
                           data=bytes(fr.encode(values)))

    def decode(self, msg):
        fr = self.db.frame_by_id(canmatrix.ArbitrationId(id=msg.arbitration_id, extended=False))
        if fr is None:
            return None, None
        return fr.name, {k: v.raw_value for k, v in fr.decode(bytes(msg.data)).items()}


def start_rig_sim(orni, workdir):
    log = os.path.join(workdir, "session.log")
    proc = subprocess.Popen([orni, "rig-sim", "--link", "slcan-pty", "--log", log,
                             "--duration", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 20
    path = None
    seen = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line.rstrip())
        m = re.match(r"rig-sim: connect with slcan:(\S+)", line)
        if m:
            path = m.group(1)
            break
    if path is None:
        proc.kill()
        fail("rig-sim printed no slcan pty path: " + " | ".join(seen))
    return proc, path, log


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orni", required=True)
    ap.add_argument("--dbc", required=True)
    ap.add_argument("--workdir", required=True)
    args = ap.parse_args()
    os.makedirs(args.workdir, exist_ok=True)
    dbc = Dbc(args.dbc)

    proc, path, log_path = start_rig_sim(args.orni, args.workdir)
    try:
        # 1. python-can's slcan client: C, S6, O, O at open; it ignores the replies.
        bus = can.interface.Bus(interface="slcan", channel=path, bitrate=500000,
                                sleep_after_open=0.05)
        counter = 0

        def heartbeat():
            nonlocal counter
            bus.send(dbc.encode("heartbeat", protocol_version=PROTOCOL_VERSION,
                                counter=counter % 256, host_time_ms=int(time.monotonic() * 1000)))
            counter += 1

        def receive_until(pred, timeout, what):
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                msg = bus.recv(timeout=0.05)
                if msg is None:
                    continue
                name, values = dbc.decode(msg)
                if name is None:
                    fail(f"frame id 0x{msg.arbitration_id:03X} is not in rig.dbc")
                got = pred(name, values)
                if got is not None:
                    return got
            fail(f"no {what} within {timeout} s")

        st = receive_until(lambda n, v: v if n == "status" else None, 2.0, "status frame")
        if st["state"] != 0 or st["protocol_version"] != PROTOCOL_VERSION:
            fail(f"status {st}: want idle (0) and protocol version {PROTOCOL_VERSION}")

        # 2. Heartbeat and the whole configuration, each set read back.
        heartbeat()
        config = []
        for ch in range(3):
            config += [(1, ch, 1000), (2, ch, 2000), (3, ch, 1500), (4, ch, 5000)]
        for ax, offset in enumerate((1200, -800, 3500)):
            config += [(10, ax, 1000), (11, ax, offset), (12, ax, 20000)]
        # 100 Hz: python-can 4.1's slcan reader takes one byte per read() call, too slow for the
        # 1 kHz stream on a loaded machine; interop, not throughput, is what is tested here.
        config += [(20, 0, 500), (21, 0, 100)]
        bus.send(dbc.encode("control", op=4, key=0xA5))
        receive_until(lambda n, v: v if n == "status" and int(v["flags"]) & 64 else None, 1.0,
                      "status in calibration mode")
        for i, (key, index, value) in enumerate(config):
            commit = 1 if i == len(config) - 1 else 0
            bus.send(dbc.encode("config_set", key=key, index=index, value=value, commit=commit))
            cv = receive_until(lambda n, v: v if n == "config_value" and v["key"] == key
                               and v["index"] == index else None, 1.0,
                               f"config_value for key {key}[{index}]")
            if cv["result"] != 0 or cv["value"] != value:
                fail(f"config_set key {key}[{index}]={value}: read back {cv}")
            if i % 5 == 0:
                heartbeat()
        bus.send(dbc.encode("control", op=5, key=0xA5))

        # 3. The stream: the weight on z.
        forces = []
        deadline = time.monotonic() + 6.0
        last_hb = time.monotonic()
        while len(forces) < 150 and time.monotonic() < deadline:
            if time.monotonic() - last_hb > 0.05:
                heartbeat()
                last_hb = time.monotonic()
            msg = bus.recv(timeout=0.05)
            if msg is None:
                continue
            name, values = dbc.decode(msg)
            if name == "loadcell":
                forces.append(values["force_z_mN"])
        if len(forces) < 150:
            fail(f"only {len(forces)} loadcell frames in 6 s (100 Hz configured)")
        mean = sum(forces) / len(forces)
        if abs(mean - (-490.5)) > 15:
            fail(f"mean force_z {mean:.1f} mN, want the weight -490.5 mN")
        print(f"python-can: {len(forces)} loadcell frames, mean force_z {mean:.1f} mN; "
              f"{counter} heartbeats sent")
        bus.shutdown()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            fail("rig-sim did not stop within 10 s of SIGINT")
    if proc.returncode != 0:
        fail(f"rig-sim exited {proc.returncode} after SIGINT: {out}")
    print(out.strip().splitlines()[-1])

    # 4. The session log through python-can's candump reader and canmatrix.
    # Every line carries its direction (python-can's R/T marker, read into is_rx): the rig
    # received (R) what the host sent and transmitted (T) the rest, whatever the ids say.
    names = []
    host_sent = {"heartbeat", "config_set", "control"}
    for msg in can.CanutilsLogReader(log_path):
        name, _ = dbc.decode(msg)
        if name is None:
            fail(f"log frame id 0x{msg.arbitration_id:03X} is not in rig.dbc")
        if msg.channel != "orni0":
            fail(f"log channel {msg.channel!r}, want 'orni0'")
        if msg.is_rx != (name in host_sent):
            fail(f"log frame {name} has is_rx {msg.is_rx}: the marker says the wrong direction")
        names.append(name)
    for want in ("status", "heartbeat", "config_set", "config_value", "loadcell", "servo"):
        if want not in names:
            fail(f"the session log has no {want} frame")
    sets = names.count("config_set")
    values = names.count("config_value")
    if sets != len(config) or values != len(config):
        fail(f"the log has {sets} config_set and {values} config_value frames, want {len(config)}")
    first_set = names.index("config_set")
    if names.index("config_value") < first_set:
        fail("a config_value is logged before the first config_set")
    print(f"candump log: {len(names)} frames, all decoded by canmatrix")
    return 0


if __name__ == "__main__":
    sys.exit(main())
