"""The ``warp`` executor: a batch of pending trials as one MuJoCo Warp simulation, one world per trial.

It takes the specs the loop hands it (a generation's pending trials) ``batch_size`` at a time and runs each
batch through ``workers.warp_backend.evaluate``, in this process, on ``device`` (``auto``: the first GPU if
there is one, else Warp's CPU device). A batch's outcomes are yielded together when it ends, and the loop
writes them as it writes every executor's (batched writes fenced by the lease). Everything the loop relies
on holds as for ``inline``:

* **Kill -9 and resume.** Nothing of a batch reaches the store before the batch ends; a coordinator killed
  mid-batch leaves its trials pending, and the resumed run batches whatever is pending then. A world's
  trajectory depends only on its own spec (``workers.warp_backend``: serial kernels on the CPU device,
  ``DeterminismType.ALL`` on CUDA), so the rows end the same as an uninterrupted run's on the same device.
* **Attempts.** A batch runs in this process, so no worker dies under it and nothing is re-run: it yields
  no Retry, and every outcome answers its spec's attempt.
* **Cancel.** ``cancel`` is looked at between batches and between a batch's chunks of simulated time; a
  batch stopped in its middle reports nothing (its trials stay pending), so ``run`` returns soon.
* **Timeout.** ``timeout_s`` is a per-trial limit, which a batch cannot apply to one world: a batch may run
  for ``timeout_s`` times its number of trials (as long as its trials one after another at the limit) and,
  past that, every trial of it is recorded ``timeout``.

A trial of a task without a batched rollout (``workers.warp_backend.BATCHED``) is ``failed`` with a reason;
a campaign file naming this executor for such a task is refused by ``campaign.spec`` first.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator

from campaign.errors import ExecutorUnavailableError
from campaign.executors.base import Executor, Retry
from workers.contract import TrialOutcome, TrialSpec

#: Trials per batch when the file gives no ``[execution] batch_size``: a GPU wants thousands of worlds; on
#: Warp's CPU device the kernels' launch cost is shared by the batch's worlds, and 256 keeps a Table-2 sweep
#: to four batches.
DEFAULT_BATCH = {"cuda": 4096, "cpu": 256}


class WarpExecutor(Executor):
    name = "warp"

    def __init__(
        self,
        *,
        device: str | None = None,
        batch_size: int | None = None,
        trial_timeout_s: float | None = None,
        graphs: bool = True,
        chunk_steps: int | None = None,
    ) -> None:
        from workers import warp_backend as wb

        try:
            #: Warp's name of the device every batch runs on (``cpu``, ``cuda:0``), what outcomes record.
            self.device = wb.resolve_device(device)
        except wb.WarpUnavailableError as exc:
            raise ExecutorUnavailableError(f"the warp executor cannot start: {exc}") from None
        kind = "cpu" if self.device == "cpu" else "cuda"
        self.batch_size = batch_size or DEFAULT_BATCH[kind]
        self.trial_timeout_s = trial_timeout_s
        self.graphs = graphs
        #: Simulated steps between the looks at cancel and the deadline (``warp_backend.open_loop``).
        self.chunk_steps = chunk_steps
        #: Called between a batch's chunks: a seam for the crash tests (a SIGKILL in the middle of a batch).
        self.on_chunk: Callable[[], None] | None = None
        self._cancelled = False
        self._in_flight = 0
        #: Batches run and trials simulated, for benches and tests.
        self.batches = 0
        self.trials = 0

    def simulates_on(self, task: str) -> tuple[str, str] | None:
        from workers.warp_backend import BACKEND

        return (BACKEND, self.device)

    @property
    def in_flight(self) -> int:
        return self._in_flight

    def run(self, specs: Iterable[TrialSpec]) -> Iterator[TrialOutcome | Retry]:
        self._cancelled = False
        batch: list[TrialSpec] = []
        for spec in specs:
            if self._cancelled:
                return
            batch.append(spec)
            if len(batch) >= self.batch_size:
                yield from self._batch(batch)
                batch = []
        if batch and not self._cancelled:
            yield from self._batch(batch)

    def _batch(self, specs: list[TrialSpec]) -> Iterator[TrialOutcome]:
        from workers import warp_backend as wb

        limits = [s.limits.get("timeout_s") or self.trial_timeout_s for s in specs]
        deadline = time.monotonic() + sum(float(x) for x in limits if x) if all(limits) and limits else None
        self._in_flight = len(specs)

        def should_stop() -> bool:
            if self.on_chunk is not None:
                self.on_chunk()
            return self._cancelled

        options = {"chunk_steps": self.chunk_steps} if self.chunk_steps else {}
        try:
            outcomes = wb.evaluate(
                specs, self.device, deadline=deadline, should_stop=should_stop, graphs=self.graphs, **options
            )
        except wb.Cancelled:
            return
        finally:
            self._in_flight = 0
        self.batches += 1
        self.trials += len(specs)
        yield from outcomes

    def cancel(self) -> None:
        self._cancelled = True
