#!/usr/bin/env python3
"""Boots the MCU image in QEMU (netduinoplus2) and checks it talks on USART1.

    python3 firmware/mcu/qemu_smoke.py [build-arm/emulated/orni_rig.elf] [--usart N]

--usart N: the USART the socket is on (QEMU's Nth -serial is USARTN; default 1, the emulated
board's link). Another board's image runs here too, on its own link USART (the Feather's is 3):
QEMU's GPIO, RCC and TIM11 are dummies, so it boots on the emulated clock and its clock check
fails (it is not on the board it was built for), but its vector table, USART and protocol run.

--expect-fault CODE: the ready frame must say state fault with that fault code (default: idle,
no fault), e.g. 8 (clock_mismatch) for a board whose clock check fails.

--expect-diagnostics CHECK: asks for the diagnostics (diagnostics_get, 0x230) and checks the
diagnostics_clock reply (0x232): clock_check CHECK (0 not checked, 1 as defined, 2 mismatch);
prints it and the worst step (diagnostics_timing, 0x231).

--expect-clock not-checked|failed: also reads the board's clock verdict (g_verdict, board.cpp,
its layout pinned there by static_assert) from RAM through QEMU's monitor and checks it: the
emulated board reports "not checked" (checked 0), any other board's image "checked, not ok".

USART1 is bound to a TCP socket with wait=on, so nothing is lost before we connect. Checks:
the ready packet (a status frame, state idle, protocol version 1) arrives; config_get of
tick_us (key 22) and rig_id (key 31) are answered by config_value frames with valid CRCs.
Prints the boot time to the first frame. Exit 0 on success, 1 otherwise. A smoke test, not the
conformance suite of issue 8. Standard library only.
"""
import os
import re
import socket
import struct
import subprocess
import sys
import tempfile
import time


def crc16(data):  # CRC-16/CCITT-FALSE, as protocols/crc.hpp
    c = 0xFFFF
    for b in data:
        c ^= b << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
    return c


def cobs_encode(p):
    out, blk = bytearray(), bytearray()
    for b in p:
        if b == 0:
            out.append(len(blk) + 1)
            out += blk
            blk = bytearray()
        else:
            blk.append(b)
    out.append(len(blk) + 1)
    out += blk
    return bytes(out)


def cobs_decode(e):
    out, i = bytearray(), 0
    while i < len(e):
        c = e[i]
        out += e[i + 1:i + c]
        i += c
        if c < 255 and i < len(e):
            out.append(0)
    return bytes(out)


def packet(fid, data):
    p = bytes([fid & 0xFF, fid >> 8, len(data)]) + bytes(data)
    return cobs_encode(p + struct.pack('<H', crc16(p))) + b'\0'


def symbol_address(elf, fragment):
    out = subprocess.run(['arm-none-eabi-nm', elf], capture_output=True, text=True, check=True).stdout
    hits = [line.split()[0] for line in out.splitlines() if line.split()[-1].endswith(fragment)]
    if len(hits) != 1:
        raise RuntimeError(f'{len(hits)} symbols ending in {fragment} in {elf}')
    return int(hits[0], 16)


def read_words(monitor_path, addr, n):
    """n 32-bit words at addr, through QEMU's human monitor on a Unix socket."""
    with socket.socket(socket.AF_UNIX) as m:
        m.connect(monitor_path)
        m.settimeout(2)
        m.sendall(f'xp /{n}wx 0x{addr:x}\n'.encode())
        text, words, end = '', [], time.time() + 3
        while len(words) < n and time.time() < end:
            try:
                text += m.recv(4096).decode(errors='replace')
            except socket.timeout:
                continue
            words = [int(w, 16) for line in re.findall(r'^[0-9a-f]+: (.*)$', text, re.M)
                     for w in re.findall(r'0x([0-9a-f]{8})', line)]
        return words[:n]


def check_clock(elf, monitor_path, expect):
    v = read_words(monitor_path, symbol_address(elf, '9g_verdictE'), 6)
    if len(v) != 6:
        print(f'qemu_smoke: could not read the clock verdict ({v})', file=sys.stderr)
        return False
    checked, ok = v[0] & 0xFF, v[4] & 0xFF
    print(f'qemu_smoke: clock verdict checked={checked} ok={ok} expected_hz={v[2]} measured_hz={v[3]}')
    want = (0, 0) if expect == 'not-checked' else (1, 0)
    if (checked, ok) != want:
        print(f'qemu_smoke: clock verdict is not "{expect}"', file=sys.stderr)
        return False
    return True


def main():
    args = sys.argv[1:]
    usart = 1
    if '--usart' in args:
        i = args.index('--usart')
        usart = int(args[i + 1])
        del args[i:i + 2]
    expect_clock = None
    if '--expect-clock' in args:
        i = args.index('--expect-clock')
        expect_clock = args[i + 1]
        del args[i:i + 2]
        if expect_clock not in ('not-checked', 'failed'):
            print(f'qemu_smoke: --expect-clock not-checked|failed, not {expect_clock}', file=sys.stderr)
            return 2
    expect_state = (0, 0)  # idle, no fault
    if '--expect-fault' in args:
        i = args.index('--expect-fault')
        expect_state = (3, int(args[i + 1]))  # state fault with that code
        del args[i:i + 2]
    expect_diag = None
    if '--expect-diagnostics' in args:
        i = args.index('--expect-diagnostics')
        expect_diag = int(args[i + 1])
        del args[i:i + 2]
    if not 1 <= usart <= 6:
        print(f'qemu_smoke: --usart must be 1..6, not {usart}', file=sys.stderr)
        return 2
    elf = args[0] if args else 'build-arm/emulated/orni_rig.elf'
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    tmp = tempfile.mkdtemp(prefix='qemu_smoke.')
    monitor_path = os.path.join(tmp, 'monitor.sock')
    monitor = f'unix:{monitor_path},server=on,wait=off' if expect_clock else 'none'
    q = subprocess.Popen(
        ['qemu-system-arm', '-M', 'netduinoplus2', '-accel', 'tcg', '-kernel', elf, '-nographic', '-monitor', monitor,
         '-chardev', f'socket,id=s0,host=127.0.0.1,port={port},server=on,wait=on',
         *(['-serial', 'null'] * (usart - 1)), '-serial', 'chardev:s0'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.time()
        s = None
        for _ in range(100):
            try:
                s = socket.create_connection(('127.0.0.1', port))
                break
            except OSError:
                time.sleep(0.05)
        if s is None:
            print('qemu_smoke: could not connect to QEMU', file=sys.stderr)
            return 1
        t_conn = time.time()
        s.settimeout(0.2)
        buf, frames = b'', []

        def pump(seconds, want):
            nonlocal buf
            end = time.time() + seconds
            while time.time() < end and not want():
                try:
                    d = s.recv(4096)
                except socket.timeout:
                    continue
                if not d:
                    break
                buf += d
                while b'\0' in buf:
                    pkt, buf = buf.split(b'\0', 1)
                    if not pkt:
                        continue
                    p = cobs_decode(pkt)
                    if len(p) < 5 or crc16(p[:-2]) != struct.unpack('<H', p[-2:])[0]:
                        frames.append((time.time() - t_conn, -1, b''))
                        continue
                    frames.append((time.time() - t_conn, p[0] | p[1] << 8, p[3:3 + p[2]]))

        pump(3, lambda: frames)
        ok = True
        if not frames or frames[0][1] != 0x110 or frames[0][2][2] != 1:
            print(f'qemu_smoke: no ready status frame (got {frames[:1]})', file=sys.stderr)
            ok = False
        else:
            state, fault = frames[0][2][0], frames[0][2][1]
            print(f'qemu_smoke: ready status frame {frames[0][0] * 1000:.0f} ms after connect '
                  f'({(time.time() - t0):.2f} s after launch), state {state}, fault {fault}')
            if (state, fault) != expect_state:
                print(f'qemu_smoke: ready state {state}, fault {fault}; expected {expect_state}',
                      file=sys.stderr)
                ok = False
        s.sendall(packet(0x210, [22, 0]) + packet(0x210, [31, 0]))
        values = lambda: {f[2][0]: f[2] for f in frames if f[1] == 0x220}
        pump(3, lambda: 22 in values() and 31 in values())
        v = values()
        for key, name in ((22, 'tick_us'), (31, 'rig_id')):
            if key not in v:
                print(f'qemu_smoke: no config_value for {name}', file=sys.stderr)
                ok = False
            else:
                val, res = struct.unpack('<iB', v[key][2:7])
                print(f'qemu_smoke: {name} = {val} (0x{val & 0xFFFFFFFF:08x}), result {res}')
        if expect_diag is not None:
            token = 0x5A
            s.sendall(packet(0x230, [token]))
            replies = lambda: {f[1]: f[2] for f in frames if f[1] in (0x231, 0x232) and f[2][:1] == bytes([token])}
            pump(3, lambda: len(replies()) == 2)
            r = replies()
            if 0x232 not in r or 0x231 not in r:
                print('qemu_smoke: no diagnostics_timing and diagnostics_clock replies', file=sys.stderr)
                ok = False
            else:
                source, check, hz = r[0x232][1], r[0x232][2], struct.unpack('<I', r[0x232][3:7])[0]
                step = r[0x231][1] | r[0x231][2] << 8 | r[0x231][3] << 16
                print(f'qemu_smoke: diagnostics: clock_source {source}, clock_check {check}, '
                      f'clock_hz {hz}, step_cycles_max {step}')
                if check != expect_diag:
                    print(f'qemu_smoke: clock_check {check}, expected {expect_diag}', file=sys.stderr)
                    ok = False
        if expect_clock and not check_clock(elf, monitor_path, expect_clock):
            ok = False
        if any(f[1] == -1 for f in frames):
            print('qemu_smoke: a packet failed its CRC', file=sys.stderr)
            ok = False
        s.close()
        return 0 if ok else 1
    finally:
        q.terminate()
        q.wait()
        if os.path.exists(monitor_path):
            os.unlink(monitor_path)
        os.rmdir(tmp)


if __name__ == '__main__':
    sys.exit(main())
