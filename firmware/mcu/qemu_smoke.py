#!/usr/bin/env python3
"""Boots the MCU image in QEMU (netduinoplus2) and checks it talks on USART1.

    python3 firmware/mcu/qemu_smoke.py [build-arm/emulated/orni_rig.elf]

USART1 is bound to a TCP socket with wait=on, so nothing is lost before we connect. Checks:
the ready packet (a status frame, state idle, protocol version 1) arrives; config_get of
tick_us (key 22) and rig_id (key 31) are answered by config_value frames with valid CRCs.
Prints the boot time to the first frame. Exit 0 on success, 1 otherwise. A smoke test, not the
conformance suite of issue 8. Standard library only.
"""
import socket
import struct
import subprocess
import sys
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


def main():
    elf = sys.argv[1] if len(sys.argv) > 1 else 'build-arm/emulated/orni_rig.elf'
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    q = subprocess.Popen(
        ['qemu-system-arm', '-M', 'netduinoplus2', '-accel', 'tcg', '-kernel', elf, '-nographic', '-monitor', 'none',
         '-chardev', f'socket,id=s0,host=127.0.0.1,port={port},server=on,wait=on',
         '-serial', 'chardev:s0'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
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
        if not frames or frames[0][1] != 0x110 or frames[0][2][0] != 0 or frames[0][2][2] != 1:
            print(f'qemu_smoke: no ready status frame (got {frames[:1]})', file=sys.stderr)
            ok = False
        else:
            print(f'qemu_smoke: ready status frame {frames[0][0] * 1000:.0f} ms after connect '
                  f'({(time.time() - t0):.2f} s after launch)')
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
        if any(f[1] == -1 for f in frames):
            print('qemu_smoke: a packet failed its CRC', file=sys.stderr)
            ok = False
        s.close()
        return 0 if ok else 1
    finally:
        q.terminate()
        q.wait()


if __name__ == '__main__':
    sys.exit(main())
