"""The PI controller node of the dora-rs loop: one "u" for each "yr" it gets."""

import pyarrow as pa
from dora import Node

from loop_math import PI

node = Node()
pi = PI()
for event in node:
    if event["type"] == "INPUT":
        y, r = event["value"].to_pylist()
        node.send_output("u", pa.array([pi.step(y, r)]))
    elif event["type"] in ("STOP", "ERROR"):
        break
