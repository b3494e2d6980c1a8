"""The ezmsg loop: a Plant unit and a Controller unit, each in its own process
(Collection.process_components; started with multiprocessing's spawn), one message each way a
tick, lockstep, through a GraphServer of its own on 127.0.0.1 (a free port).

    python bench/peers/ezmsg_loop.py --seconds 3 --out result.json    # {"ticks": N, "wall_s": W}

The clock starts at the plant's first message, sent SETTLE_S after the units started (ezmsg
connects a publisher to its subscribers asynchronously: a message sent before is lost and the
loop would never start), and stops after the last tick's reply; ticks run until --seconds."""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing
import time

import ezmsg.core as ez

from loop_math import DT, PI, plant, setpoint

SETTLE_S = 0.5


class PlantSettings(ez.Settings):
    seconds: float = 3.0
    out: str = "ezmsg_loop.json"


class Plant(ez.Unit):
    SETTINGS = PlantSettings
    INPUT_U = ez.InputStream(float)
    OUTPUT_YR = ez.OutputStream(tuple)

    async def initialize(self) -> None:
        self.y, self.k, self.t0 = 0.0, 0, 0.0

    @ez.publisher(OUTPUT_YR)
    async def kick(self):
        await asyncio.sleep(SETTLE_S)
        self.t0 = time.perf_counter()
        yield self.OUTPUT_YR, (self.y, setpoint(0.0))

    @ez.subscriber(INPUT_U)
    @ez.publisher(OUTPUT_YR)
    async def on_u(self, u: float):
        self.y = plant(self.y, u)
        self.k += 1
        wall = time.perf_counter() - self.t0
        if wall >= self.SETTINGS.seconds or self.k >= 10_000_000:
            with open(self.SETTINGS.out, "w") as f:
                json.dump({"ticks": self.k, "wall_s": wall, "y": self.y}, f)
            raise ez.NormalTermination
        yield self.OUTPUT_YR, (self.y, setpoint(self.k * DT))


class Controller(ez.Unit):
    INPUT_YR = ez.InputStream(tuple)
    OUTPUT_U = ez.OutputStream(float)

    async def initialize(self) -> None:
        self.pi = PI()

    @ez.subscriber(INPUT_YR)
    @ez.publisher(OUTPUT_U)
    async def on_yr(self, yr: tuple):
        yield self.OUTPUT_U, self.pi.step(*yr)


class Loop(ez.Collection):
    SETTINGS = PlantSettings
    PLANT = Plant()
    CONTROLLER = Controller()

    def configure(self) -> None:
        self.PLANT.apply_settings(self.SETTINGS)

    def network(self) -> ez.NetworkDefinition:
        return ((self.PLANT.OUTPUT_YR, self.CONTROLLER.INPUT_YR),
                (self.CONTROLLER.OUTPUT_U, self.PLANT.INPUT_U))

    def process_components(self):
        return (self.PLANT, self.CONTROLLER)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", default="ezmsg_loop.json")
    args = ap.parse_args()
    multiprocessing.set_start_method("spawn")
    server = ez.GraphServer()
    server.start(("127.0.0.1", 0))
    try:
        ez.run(LOOP=Loop(PlantSettings(seconds=args.seconds, out=args.out)), graph_address=server.address)
    finally:
        server.stop()


if __name__ == "__main__":
    main()
