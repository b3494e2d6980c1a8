"""Where a campaign's cases run: a local pool of worker processes, or a Dask cluster.

Both hand :func:`dataflow.campaign.case.run_case` its arguments and yield the rows as the cases
finish.  The local pool's workers are ``spawn``-ed (zenoh hangs in a forked child) and stay alive
across cases, so imports and numba's compiled kernels load once per worker.  A worker that dies
(killed, out of memory) turns its case into an error row; the pool is rebuilt and the campaign
goes on.  With Dask, ``--cluster tcp://HOST:PORT`` names a running scheduler (``dask scheduler``;
``dask worker tcp://HOST:PORT`` on each machine, or dask-jobqueue / dask-kubernetes, which start
the same workers on Slurm or Kubernetes); the workers need this project installed.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Iterator

from .case import run_case
from .plan import Campaign, Case

__all__ = ["LocalPool", "DaskPool", "error_row"]


def error_row(case: Case, message: str) -> dict:
    """The row of a case that could not run at all (its worker died)."""
    return {"case": case.id, "index": case.index, "graph": case.graph.rsplit("/", 1)[-1], "seed": case.seed,
            **{f"tag.{k}": v for k, v in case.tags.items()}, **case.factors,
            "status": "error", "error": message, "passed": False, "wall_s": None, "log": ""}


class LocalPool:
    """``workers`` processes on this machine."""

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))
        self._ex: ProcessPoolExecutor | None = None

    def _executor(self) -> ProcessPoolExecutor:
        if self._ex is None:
            self._ex = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
        return self._ex

    def run(self, campaign: Campaign, cases: list[Case], out_dir: str) -> Iterator[dict]:
        queue = list(reversed(cases))
        running: dict[Any, Case] = {}
        while queue or running:
            while queue and len(running) < 2 * self.workers:   # a short queue: Ctrl-C stops soon
                case = queue.pop()
                try:
                    running[self._executor().submit(run_case, campaign, case, out_dir)] = case
                except BrokenProcessPool:
                    queue.append(case)
                    self._rebuild()
            done, _ = wait(list(running), timeout=1.0, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                case = running.pop(fut)
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    broken = True
                    yield error_row(case, "the worker process running this case died")
                except Exception as exc:   # pickling and the like: the case, not the campaign
                    yield error_row(case, f"{type(exc).__name__}: {exc}")
            if broken:   # the others of the broken pool are lost too: run them again
                queue.extend(reversed(list(running.values())))
                running.clear()
                self._rebuild()

    def _rebuild(self) -> None:
        if self._ex is not None:
            self._ex.shutdown(wait=False, cancel_futures=True)
        self._ex = None

    def close(self, cancel: bool = False) -> None:
        if self._ex is not None:
            self._ex.shutdown(wait=not cancel, cancel_futures=True)
            if cancel:   # Ctrl-C: the workers get SIGTERM, not a wait for their cases to end
                for p in list(getattr(self._ex, "_processes", {}).values()):
                    try:
                        p.terminate()
                    except OSError:
                        pass
            self._ex = None


class DaskPool:
    """The workers of a running Dask scheduler; kept logs ride back with their rows unless the
    workers share ``--out`` (``shared_out``)."""

    def __init__(self, address: str, shared_out: bool = False):
        try:
            from distributed import Client
        except ImportError:
            raise ValueError("--cluster needs Dask's distributed package: pip install -e '.[cluster]'") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"--cluster {address}: cannot reach the Dask scheduler ({exc})") from None
        self.shared_out = shared_out
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def run(self, campaign: Campaign, cases: list[Case], out_dir: str) -> Iterator[dict]:
        import secrets
        from distributed import as_completed
        token = secrets.token_hex(4)   # two submissions of one campaign never share a task key
        futures = {self.client.submit(run_case, campaign, case, out_dir, not self.shared_out, pure=False,
                                      key=f"dataflow-case-{token}-{case.id}"): case for case in cases}
        self._futures = list(futures)
        for fut in as_completed(futures):
            case = futures[fut]
            try:
                yield fut.result()
            except Exception as exc:   # the worker died, or the case could not be sent
                yield error_row(case, f"on the cluster: {type(exc).__name__}: {exc}")

    def close(self, cancel: bool = False) -> None:
        if cancel:
            self.client.cancel(getattr(self, "_futures", []))
        self.client.close()
