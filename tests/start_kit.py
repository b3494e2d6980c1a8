"""Components for the start-up tests."""

from __future__ import annotations

import threading

from dataflow import Component, Output

from tests.kit import Num


class HangInSetup(Component):
    """Never finishes its set-up: a worker stuck while starting."""

    out = Output(Num)

    def setup(self):
        threading.Event().wait()   # until the process is killed

    def step(self, now, inputs):
        return {"out": Num(v=1.0)}
