#!/usr/bin/python3
"""Cross-checks protocols/rig.dbc and our codec with canmatrix, a DBC implementation nobody here
wrote: canmatrix loads the DBC, decodes the sample frames our codec encoded (written by
sample_frames) and must find the same physical values; it also encodes those values and must
produce our bytes, and its view of every message and signal must match our catalogue, the
named values of every enumerated signal (the DBC's VAL_ tables) included.

Run with Debian's python3 (python3-canmatrix), not a pyenv one first on PATH:
  /usr/bin/python3 canmatrix_check.py --dbc protocols/rig.dbc --samples samples.txt [--helper sample_frames]
With --helper, runs it first and writes its output to --samples. Exits 1 on any mismatch.
"""
import argparse
import decimal
import logging
import re
import subprocess
import sys

logging.basicConfig(level=logging.ERROR)  # canmatrix logs missing optional formats at import

import canmatrix  # noqa: E402
import canmatrix.formats  # noqa: E402


def parse_samples(path):
    messages, fields, frames, values_of = {}, {}, [], {}
    with open(path, encoding="ascii") as f:
        for lineno, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "#":
                if parts[1] == "message":
                    ident = int(parts[2], 16)
                    messages[ident] = {"name": parts[3], "dlc": int(parts[4]), "sender": parts[5]}
                    fields[ident] = []
                elif parts[1] == "field":
                    fields[int(parts[2], 16)].append({
                        "name": parts[3], "start": int(parts[4]), "bits": int(parts[5]),
                        "signed": parts[6] == "s", "min": int(parts[7]), "max": int(parts[8]),
                        "unit": "" if parts[9] == "-" else parts[9]})
                elif parts[1] == "values":
                    # <value>=<name> pairs; a name may hold spaces ("PLL from HSE"), so a
                    # pair ends where the next " <digits>=" begins.
                    rest = line.split(None, 4)[4] if len(parts) > 4 else ""
                    table = {int(v): n.strip()
                             for v, n in re.findall(r"(\d+)=(.*?)(?=\s+\d+=|$)", rest.strip())}
                    values_of[(int(parts[2], 16), parts[3])] = table
                continue
            ident = int(parts[0], 16)
            data = b"" if parts[1] == "-" else bytes.fromhex(parts[1])
            values = {}
            for kv in parts[2:]:
                name, value = kv.split("=", 1)
                values[name] = int(value)
            frames.append((lineno, ident, data, values))
    return messages, fields, frames, values_of


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dbc", required=True)
    ap.add_argument("--samples", required=True)
    ap.add_argument("--helper", help="sample_frames executable to run first")
    args = ap.parse_args()

    if args.helper:
        with open(args.samples, "w", encoding="ascii") as out:
            subprocess.run([args.helper], stdout=out, check=True)

    messages, fields, frames, values_of = parse_samples(args.samples)
    db = canmatrix.formats.loadp_flat(args.dbc)
    if db is None:
        print(f"canmatrix could not load {args.dbc}")
        return 1

    errors = []

    def error(text):
        errors.append(text)
        if len(errors) <= 50:
            print("MISMATCH:", text)

    # canmatrix's reading of the DBC against our catalogue.
    dbc_ids = sorted(fr.arbitration_id.id for fr in db.frames)
    if dbc_ids != sorted(messages):
        error(f"DBC frame ids {[hex(i) for i in dbc_ids]} != catalogue {[hex(i) for i in sorted(messages)]}")
    for ident, m in messages.items():
        fr = db.frame_by_id(canmatrix.ArbitrationId(id=ident, extended=False))
        if fr is None:
            error(f"{m['name']} (0x{ident:03X}) not in the DBC")
            continue
        where = f"{m['name']} (0x{ident:03X})"
        if fr.name != m["name"]:
            error(f"{where}: DBC name {fr.name}")
        if fr.arbitration_id.extended:
            error(f"{where}: DBC says extended id")
        if fr.size != m["dlc"]:
            error(f"{where}: DBC size {fr.size} != dlc {m['dlc']}")
        sender = "Host" if m["sender"] == "host" else "Rig"
        receiver = "Rig" if sender == "Host" else "Host"
        if list(fr.transmitters) != [sender]:
            error(f"{where}: DBC transmitters {fr.transmitters} != [{sender}]")
        names = [s.name for s in fr.signals]
        if names != [f["name"] for f in fields[ident]]:
            error(f"{where}: DBC signals {names} != {[f['name'] for f in fields[ident]]}")
        for f in fields[ident]:
            try:
                s = fr.signal_by_name(f["name"])
            except KeyError:
                s = None
            if s is None:
                error(f"{where}.{f['name']}: not in the DBC")
                continue
            got = (s.get_startbit(bit_numbering=1, start_little=True), s.size, s.is_little_endian,
                   s.is_signed, s.is_float, s.factor, s.offset, s.min, s.max, s.unit,
                   list(s.receivers))
            want = (f["start"], f["bits"], True, f["signed"], False, 1, 0, f["min"], f["max"],
                    f["unit"], [receiver])
            if got != want:
                error(f"{where}.{f['name']}: canmatrix reads (start, bits, little, signed, float, "
                      f"factor, offset, min, max, unit, receivers) {got}, catalogue {want}")
            named = {int(k): v for k, v in s.values.items()}
            if named != values_of.get((ident, f["name"]), {}):
                error(f"{where}.{f['name']}: canmatrix reads the named values {named}, catalogue "
                      f"{values_of.get((ident, f['name']), {})}")

    # Decode our frames with canmatrix; encode our values with canmatrix.
    covered = set()
    named_decodes = 0
    for lineno, ident, data, values in frames:
        where = f"line {lineno}: 0x{ident:03X} {data.hex().upper()}"
        fr = db.frame_by_id(canmatrix.ArbitrationId(id=ident, extended=False))
        if fr is None:
            error(f"{where}: id not in the DBC")
            continue
        covered.add(ident)
        try:
            decoded = fr.decode(bytes(data))
        except Exception as e:  # canmatrix raises its own types for length errors
            error(f"{where}: canmatrix cannot decode: {e!r}")
            continue
        if set(decoded) != set(values):
            error(f"{where}: canmatrix decodes signals {sorted(decoded)}, we wrote {sorted(values)}")
        for name, ours in values.items():
            if name not in decoded:
                continue
            phys = decoded[name].phys_value
            if decimal.Decimal(phys) != decimal.Decimal(ours):
                error(f"{where}: {name}: canmatrix {phys}, codec {ours}")
            if decoded[name].raw_value != ours:
                error(f"{where}: {name}: canmatrix raw {decoded[name].raw_value}, codec {ours}")
            table = values_of.get((ident, name))
            if table is not None and ours in table:
                named_decodes += 1
                if decoded[name].named_value != table[ours]:
                    error(f"{where}: {name}: canmatrix shows {decoded[name].named_value!r}, "
                          f"the catalogue names {ours} {table[ours]!r}")
        try:
            encoded = bytes(fr.encode(values))
        except Exception as e:
            error(f"{where}: canmatrix cannot encode {values}: {e!r}")
            continue
        if encoded != data:
            error(f"{where}: canmatrix encodes {values} as {encoded.hex().upper()}")

    missing = sorted(set(messages) - covered)
    if missing:
        error(f"no sample frames for {[hex(i) for i in missing]}")
    for (ident, name) in [(0x110, "state"), (0x110, "fault_code"), (0x020, "code")]:
        if not values_of.get((ident, name)):
            error(f"no named values for 0x{ident:03X} {name} in the samples")
    if named_decodes < 100:
        error(f"only {named_decodes} decoded values were named ones")
    if len(frames) < 10 * len(messages):
        error(f"only {len(frames)} sample frames")

    if errors:
        print(f"{len(errors)} mismatches between canmatrix ({args.dbc}) and our codec")
        return 1
    print(f"canmatrix agrees with the codec on {len(frames)} frames of {len(messages)} messages, "
          f"and names {named_decodes} enumerated values as the catalogue does")
    return 0


if __name__ == "__main__":
    sys.exit(main())
