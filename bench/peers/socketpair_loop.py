"""The Python floor: the plant here, the PI controller in a second Python process, one
struct-packed message each way a tick over a socketpair (AF_UNIX stream), lockstep.

    python bench/peers/socketpair_loop.py --seconds 3     # prints {"ticks": N, "wall_s": W}

The clock starts when the controller's process has said it is ready (its start-up is not
timed) and stops after the last tick's reply; ticks run until --seconds have passed."""

from __future__ import annotations

import argparse
import json
import math
import socket
import struct
import subprocess
import sys
import time

from loop_math import DT, PI, plant, setpoint

YR = struct.Struct("<dd")       # plant -> controller: y, r (r NaN: stop)
U = struct.Struct("<d")         # controller -> plant: u (the first one, NaN: ready)


def recv_exact(s: socket.socket, n: int) -> bytes:
    b = s.recv(n)
    while len(b) < n:
        more = s.recv(n - len(b))
        if not more:
            raise EOFError("the other side closed the socket")
        b += more
    return b


def controller(fd: int) -> None:
    s = socket.socket(fileno=fd)
    pi = PI()
    s.sendall(U.pack(math.nan))
    while True:
        y, r = YR.unpack(recv_exact(s, YR.size))
        if math.isnan(r):
            return
        s.sendall(U.pack(pi.step(y, r)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--max-ticks", type=int, default=10_000_000)
    ap.add_argument("--controller", type=int, metavar="FD", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.controller is not None:
        return controller(args.controller)
    mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    child = subprocess.Popen([sys.executable, __file__, "--controller", str(theirs.fileno())],
                             pass_fds=(theirs.fileno(),))
    theirs.close()
    try:
        mine.settimeout(30.0)
        recv_exact(mine, U.size)                       # the controller is up
        y, k, t0 = 0.0, 0, time.perf_counter()
        end = t0 + args.seconds
        while k < args.max_ticks:
            mine.sendall(YR.pack(y, setpoint(k * DT)))
            (u,) = U.unpack(recv_exact(mine, U.size))
            y = plant(y, u)
            k += 1
            if time.perf_counter() >= end:
                break
        wall = time.perf_counter() - t0
        mine.sendall(YR.pack(y, math.nan))
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    print(json.dumps({"ticks": k, "wall_s": wall, "y": y}))


if __name__ == "__main__":
    main()
