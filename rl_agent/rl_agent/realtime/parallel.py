"""Real-time planning: model learning and UCT planning in threads beside the acting thread.

The paper's RTMBA architecture (section 3.1). Three threads share lock-guarded state:

- acting (the caller: the agent node's callback or the runner's loop): :meth:`submit`
  queues each experience for the model and returns at once; :meth:`act` moves the
  planning root to the new state and returns the greedy action of the search at its
  deadline. It never waits on learning; on planning only for the end of one rollout:
  if no chunk of rollouts (``chunk_seconds``) has finished from the new root by the
  deadline (at once in the immediate mode), it interrupts the chunk under way
  (:meth:`UCT.set_interrupted`), which ends with its rollout under way.
- model learning: takes every queued experience, trains the model, and publishes the
  result for the planner by reference swap: a :class:`FactoredModel`, bare or in an
  exploration wrapper, publishes its packed forests (a
  :class:`~rl_agent.models.packed.PackedModel` plus its generation, read-only arrays: a
  later update packs new arrays, reusing the pieces of unchanged trees, and never writes
  into a published one) with the wrapper's bonus arrays (likewise rebuilt, never
  changed), so the planner never waits on training and never
  sees a half-built model; any other model is updated under the model lock, which the
  planner holds while it asks that model.
- planning: runs UCT rollouts from the latest root against the latest published model,
  one chunk at a time; it alone touches the search tables (the acting thread reads the
  root's values under the search lock, between chunks; at a deadline it takes the greedy
  action the planning thread leaves after each chunk, without waiting). A new model
  generation is taken between chunks: :meth:`UCT.plan_on_new_model` is O(1), caps and
  cached predictions are re-validated lazily.

Timing modes: ``wait=True`` (the release's behaviour) returns the action ``period``
seconds after the step began; ``wait=False`` returns at once with the best action found so
far, planning going on between states (for a robot that publishes at its own rate). In
both, an action never waits on the model thread. A third mode, ``rollouts=N``, is for
reproducible experiments rather than robots: each action first waits until the model
thread trained on every queued experience, then until the planning thread ran exactly N
rollouts from the new state on that model (it then idles until the next state). The
threads then do the sequential agent's work in the same order, on their own random
streams, so the actions depend on the seed only, not on the machine's load.

An exception in a background thread stops the agent: the next :meth:`act` or
:meth:`submit` stops the other thread and raises it as
:class:`~rl_agent.realtime.workers.WorkerError`.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from rl_agent.models.exploration import packed_form
from rl_agent.models.model import Change, Model
from rl_agent.planners.uct import UCT
from rl_agent.realtime.workers import Worker, WorkerError
from rl_common import Experience

#: Update durations :class:`RealTimeStats` keeps (the memory stays bounded).
UPDATE_HISTORY = 10_000


@dataclass(frozen=True)
class RealTimeStats:
    """Cumulative figures of the background threads.

    Attributes:
        rollouts: rollouts the planning thread finished.
        plan_seconds: wall seconds the planning thread spent searching (rollouts /
            plan_seconds is its search rate).
        planner_cpu: CPU seconds of the planning thread.
        updates: model updates (batches of queued experiences trained on).
        changes: updates that changed the model (a new generation published).
        update_seconds: wall seconds of each of the last :data:`UPDATE_HISTORY` updates,
            oldest first (train and publish).
        learner_cpu: CPU seconds of the model-learning thread.
    """

    rollouts: int
    plan_seconds: float
    planner_cpu: float
    updates: int
    changes: int
    update_seconds: tuple[float, ...]
    learner_cpu: float


class RealTimePlanner:
    """Trains ``model`` and plans with ``planner`` in two threads (see the module docstring).

    Args:
        model: the model to learn; the planner must plan on it (``planner.set_model``).
        planner: a UCT planner.
        period: seconds per action (1 / actrate).
        wait: return each action ``period`` after its step began (True) or at once.
        rollouts: if > 0, the reproducible mode instead (see the module docstring): each
            action waits for the model to train on every queued experience, then for
            exactly this many rollouts from its state.
        histories: the model takes the past actions with each experience (a model with a
            history); a :class:`FactoredModel`, bare or wrapped, always gets them.
        chunk_seconds: planning time between two looks at the root and the model (the
            acting thread interrupts a longer chunk, and waits for its rollout under way).
        nice: added to the planning thread's niceness on Linux (capped at 19; 0: none;
            elsewhere ignored, where a priority is not per thread).
        clock: the monotonic clock of the deadlines.

    Raises:
        ValueError: for a non-positive ``period`` or ``chunk_seconds``, a negative
            ``rollouts``, or ``nice`` outside [0, 19].
    """

    def __init__(
        self,
        model: Model,
        planner: UCT,
        *,
        period: float,
        wait: bool = True,
        rollouts: int = 0,
        histories: bool = False,
        chunk_seconds: float = 0.002,
        nice: int = 0,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        if period <= 0 or chunk_seconds <= 0 or rollouts < 0 or not 0 <= nice <= 19:
            raise ValueError("need period > 0, chunk_seconds > 0, rollouts >= 0 and "
                             "nice in [0, 19]")
        self.model = model
        self.planner = planner
        self.period = float(period)
        self.wait = bool(wait)
        self.rollouts = int(rollouts)
        self.histories = bool(histories)
        self.chunk_seconds = float(chunk_seconds)
        self.nice = int(nice)
        self.clock = clock
        self._model_lock = threading.Lock()
        self._search_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._queue: list[tuple[Experience, tuple[int, ...]]] = []
        self._queued = threading.Condition(self._state_lock)
        self._root: tuple[np.ndarray, tuple[int, ...]] | None = None
        self._root_rollouts = 0  # rollouts run from the current root
        self._best: tuple[object, int] | None = None  # (root, its greedy action) after a chunk
        self._progress = threading.Condition(self._state_lock)
        self._root_set = threading.Event()
        self._training = False
        #: what the planner plans on: a packed form (a model that packs), else a token
        #: replaced at each change
        self._published: object = packed_form(model)
        self._packs = self._published is not None
        self._rollouts = 0
        self._plan_seconds = 0.0
        self._planner_cpu = 0.0
        self._updates = 0
        self._changes = 0
        self._update_seconds: deque[float] = deque(maxlen=UPDATE_HISTORY)
        self._learner_cpu = 0.0
        if self._packs:  # plan on what the model knows now
            self.planner.plan_on_packed(self._published)
        self._taken = self._published
        self._workers = (
            Worker("model learning", self._learn_loop, wake=self._wake_learner),
            Worker("planning", self._plan_loop, wake=self._root_set.set),
        )
        for worker in self._workers:
            worker.start()

    # -- the acting thread ------------------------------------------------------------

    def submit(
        self, experiences: Sequence[Experience], histories: Sequence[tuple[int, ...]]
    ) -> None:
        """Queue experiences (with the history before each) for the model thread.

        Raises:
            WorkerError: if a background thread failed.
        """
        self.check()
        with self._queued:
            self._queue.extend(zip(experiences, histories, strict=True))
            self._queued.notify()

    def act(self, state: np.ndarray, history: Sequence[int], started: float) -> int:
        """Move the root to ``state`` and return the search's action at the deadline.

        ``started`` is the clock reading when the step began (the deadline is ``started +
        period`` in the waiting mode).

        Raises:
            WorkerError: if a background thread failed.
        """
        self.check()
        root = (np.asarray(state, dtype=np.float64).copy(), tuple(history))
        with self._progress:
            while self.rollouts and (self._queue or self._training) and not self._stopped():
                self._progress.wait(0.05)  # the reproducible mode: the model first
            self._root, self._root_rollouts = root, 0
        self._root_set.set()
        if self.rollouts:
            with self._progress:
                while self._root_rollouts < self.rollouts and not self._stopped():
                    self._progress.wait(0.05)
            self.check()
        elif self.wait:
            left = started + self.period - self.clock()
            if left > 0:
                time.sleep(left)
            self.check()
            with self._state_lock:
                best = self._best
            if best is not None and best[0] is root:
                return best[1]  # the planner's choice after its last chunk: no wait
        if not self.rollouts:  # a chunk under way ends with its rollout under way
            self.planner.set_interrupted(True)
        with self._search_lock:
            self.planner.set_interrupted(False)
            return self.planner.greedy_action(*root)

    def check(self) -> None:
        """Raise the error of a failed background thread, if any, after stopping both.

        Raises:
            WorkerError: from the thread's exception.
        """
        try:
            for worker in self._workers:
                worker.check()
        except WorkerError:
            self.close()
            raise

    def drain(self, timeout: float = 30.0) -> None:
        """Wait until every queued experience was trained on (for tests and saving).

        Raises:
            TimeoutError: if the queue is not empty within ``timeout`` seconds.
            WorkerError: if a background thread failed.
        """
        end = time.monotonic() + timeout
        while True:
            self.check()
            with self._state_lock:
                if not self._queue and not self._training:
                    return
            if time.monotonic() > end:
                raise TimeoutError("the model thread did not finish its queue in time")
            time.sleep(0.001)

    @property
    def stats(self) -> RealTimeStats:
        """The background threads' figures so far (see :class:`RealTimeStats`)."""
        with self._state_lock:
            return RealTimeStats(self._rollouts, self._plan_seconds, self._planner_cpu,
                                 self._updates,
                                 self._changes, tuple(self._update_seconds), self._learner_cpu)

    def close(self, timeout: float = 120.0) -> None:
        """Stop and join both threads (idempotent).

        A model update under way finishes first, and a chunk of rollouts is interrupted
        after its rollout under way (the first run of the compiled code compiles it, which
        can take tens of seconds).

        Raises:
            RuntimeError: if a thread did not end within ``timeout`` seconds.
        """
        self.planner.set_interrupted(True)
        try:
            for worker in self._workers:
                worker.stop(timeout)
        finally:
            self.planner.set_interrupted(False)
        with self._progress:
            self._progress.notify_all()

    def _stopped(self) -> bool:
        return any(worker.stopping.is_set() for worker in self._workers)

    # -- the model-learning thread -----------------------------------------------------

    def _wake_learner(self) -> None:
        with self._queued:
            self._queued.notify_all()

    def _learn_loop(self, stop: threading.Event) -> None:
        cpu0 = time.thread_time()
        while not stop.is_set():
            with self._queued:
                while not self._queue and not stop.is_set():
                    self._queued.wait()
                batch, self._queue = self._queue, []
                self._training = bool(batch)
            if not batch:
                continue
            start = self.clock()
            experiences = [e for e, _ in batch]
            histories = [h for _, h in batch]
            if self._packs:
                changed = self.model.update(experiences, histories) & Change.OUTCOMES
                packed = packed_form(self.model) if changed else None
            else:  # another model (R-MAX, a wrapper of it) takes histories if it has one
                with self._model_lock:
                    result = (self.model.update(experiences, histories) if self.histories
                              else self.model.update(experiences))
                changed = result & Change.OUTCOMES
                packed = None
            with self._progress:
                if changed:
                    self._published = packed if self._packs else object()
                    self._changes += 1
                self._updates += 1
                self._update_seconds.append(self.clock() - start)
                self._learner_cpu = time.thread_time() - cpu0
                self._training = False
                self._progress.notify_all()
            self._root_set.set()

    # -- the planning thread -----------------------------------------------------------

    def _plan_loop(self, stop: threading.Event) -> None:
        if self.nice and sys.platform.startswith("linux"):  # this thread's priority only
            tid = threading.get_native_id()
            os.setpriority(os.PRIO_PROCESS, tid,
                           min(19, os.getpriority(os.PRIO_PROCESS, tid) + self.nice))
        cpu0 = time.thread_time()
        chunk = 1
        while not stop.is_set():
            self._root_set.clear()  # set after each change below: no wake-up is lost
            with self._state_lock:
                root, published = self._root, self._published
                left = self.rollouts - self._root_rollouts if self.rollouts else chunk
            if root is None or left <= 0:
                self._root_set.wait(0.05)
                continue
            with self._search_lock:
                with self._state_lock:
                    if self._root is not root:  # moved while this thread waited for the lock
                        continue
                if published is not self._taken:
                    self._taken = published
                    if self._packs:
                        self.planner.plan_on_packed(published)
                    else:
                        self.planner.plan_on_new_model()
                start = self.clock()
                # left: one chunk, or in the reproducible mode every rollout still owed at
                # once (the acting thread waits for them; no model change comes meanwhile)
                if self._packs:
                    self.planner.search(*root, left)
                else:
                    with self._model_lock:
                        self.planner.search(*root, left)
                elapsed = self.clock() - start
                done = self.planner.last_rollouts
                waits = self.wait and not self.rollouts  # act() reads it at the deadline
                best = self.planner.greedy_action(*root) if waits else None
            with self._progress:
                if self._root is root:
                    self._root_rollouts += done
                    if best is not None:
                        self._best = (root, best)
                    self._progress.notify_all()
                self._rollouts += done
                self._plan_seconds += elapsed
                self._planner_cpu = time.thread_time() - cpu0
            # aim each chunk at chunk_seconds: double it while chunks are short; after a
            # long one, or one the acting thread interrupted, size it by the rate just seen
            if done < left or elapsed > self.chunk_seconds:
                rate = done / max(elapsed, 1e-9)
                chunk = max(1, min(chunk // 2, int(rate * self.chunk_seconds)))
            elif elapsed < self.chunk_seconds / 2:
                chunk = min(2 * chunk, 1 << 16)
