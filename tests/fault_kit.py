"""Components that fail on purpose, for the fault-injection tests (tests/test_faults.py)."""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass

from dataflow import Component, Input, Output

from tests.kit import Num

#: set by a test to let a component stuck in a single-process run (a thread of the test's own
#: process) go; a stuck call also gives up by itself after ``hold_s``
RELEASE = threading.Event()


class Faulty(Component):
    """Passes ``x`` on as ``y``; fails as told: ``how`` (raise | exit | hang | kill) in ``phase``
    (setup | reset | step | teardown), at tick ``at_tick`` for a step."""

    @dataclass(frozen=True)
    class Params:
        phase: str = "step"
        how: str = "raise"
        at_tick: int = 20
        hold_s: float = 120.0     # [s] how long a hang lasts at most

    x = Input(Num)
    y = Output(Num)

    def _fault(self, phase: str) -> None:
        if phase != self.params.phase:
            return
        how = self.params.how
        if how == "raise":
            raise RuntimeError(f"{phase} failed on purpose")
        if how == "exit":
            raise SystemExit(5)
        if how == "hang":
            RELEASE.wait(self.params.hold_s)
        if how == "kill":
            os._exit(9)

    def setup(self):
        self._fault("setup")

    def reset(self):
        self.k = 0
        self._fault("reset")

    def step(self, now, inputs):
        if self.k == self.params.at_tick:
            self._fault("step")
        self.k += 1
        return {"y": Num(v=inputs.x.value.v if inputs.x is not None else 0.0)}

    def teardown(self):
        self._fault("teardown")
