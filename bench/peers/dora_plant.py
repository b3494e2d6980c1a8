"""The plant node of the dora-rs loop (bench/peers.py writes the dataflow and runs it with
`dora run`): sends y and r on output "yr", integrates with the controller's "u", lockstep.
Argument: SECONDS OUT (the JSON result file {"ticks": N, "wall_s": W}).  The clock starts at
the first send, once dora has started the dataflow (both nodes up), and stops after the last
tick's reply; ticks run until SECONDS have passed."""

import json
import sys
import time

import pyarrow as pa
from dora import Node

from loop_math import DT, plant, setpoint

seconds, out = float(sys.argv[1]), sys.argv[2]
node = Node()
y, k, t0 = 0.0, 0, time.perf_counter()
end = t0 + seconds
node.send_output("yr", pa.array([y, setpoint(0.0)]))
for event in node:
    if event["type"] == "INPUT":
        y = plant(y, event["value"][0].as_py())
        k += 1
        if time.perf_counter() >= end or k >= 10_000_000:
            break
        node.send_output("yr", pa.array([y, setpoint(k * DT)]))
    elif event["type"] in ("STOP", "ERROR"):
        break
wall = time.perf_counter() - t0
with open(out, "w") as f:
    json.dump({"ticks": k, "wall_s": wall, "y": y}, f)
