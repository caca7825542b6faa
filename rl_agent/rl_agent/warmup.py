"""Compile the agents' numba code, or load it from numba's cache, before its first use.

The hot code of the models, planners and tabular agents is ``@numba.njit(cache=True)``:
each function is compiled for its argument types on its first call and the machine code is
kept in ``__pycache__`` beside the module. ``scripts/env.sh`` deletes those caches after
every build (a cached caller would keep an edited callee's old code), so the first run
after a build would compile for about a minute in its first steps, silently: the agent
node could not answer its first state. This module runs every compiled code path that
the ``experiment`` command and the nodes use, through the public APIs on tiny inputs,
once per build (``scripts/env.sh`` runs it after a build); later processes load the
compiled code from the cache in a fraction of a second.

Compiled code is specialised by argument types (dtype, dimensions, layout, read-only
flag), not by values, so small synthetic domains with the descriptions of the real ones
(float64 states, a discrete one like Taxi, a continuous one like the car or Mountain Car)
give the same specialisations as the real domains. Each stage prints one line on stderr,
``[warm-up] compiling NAME ... 12.3 s``::

    python -m rl_agent.warmup              # every stage
    python -m rl_agent.warmup --list       # the stages' names
    python -m rl_agent.warmup --stage uct  # some stages only

The agent node runs :func:`warm_up_agent` before it subscribes: its own agent, with its
options, for a few steps on a made-up domain, so that a run started without the set-up's
warm-up (a build by colcon alone) compiles before its first state, not during episode 1.

Exit codes: 0 done, 1 a stage failed (its traceback on stderr), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TextIO

import numpy as np

from rl_agent.models.exploration import MODES, ExplorationModel
from rl_agent.models.factored import FactoredModel
from rl_agent.models.forest import Combination
from rl_agent.models.model import Model
from rl_agent.models.packed import query_packed
from rl_agent.planners.base import Discretizer
from rl_agent.planners.uct import UCT
from rl_agent.registry import AGENTS, make_agent
from rl_common import Agent, EnvDescription, Experience

#: A discrete domain shaped like Taxi: 4 integer features, 6 actions, episodic, stochastic.
DISCRETE = EnvDescription(6, [0.0] * 4, [4.0, 4.0, 4.0, 3.0], 20.0, 30.0, True, True,
                          "warm-up discrete")
#: A continuous domain shaped like the car (car2to5): 4 features, 5 actions, no end.
CONTINUOUS = EnvDescription(5, [0.0] * 4, [12.0, 12.0, 0.4, 1.0], 0.0, 120.0, False, True,
                            "warm-up continuous")
#: A continuous episodic domain shaped like Mountain Car: 2 features, 3 actions.
EPISODIC = EnvDescription(3, [-1.2, -0.07], [0.6, 0.07], 0.0, 1.0, True, True,
                          "warm-up episodic")
#: The car's planning grid (the release's ``bins``).
CAR_BINS = "12,120,4,10"
#: Exploration modes that add a bonus (the others pass predictions through).
BONUS_MODES = tuple(m for m in MODES if m not in ("greedy", "epsilongreedy"))


def _state(description: EnvDescription, rng: np.random.Generator) -> np.ndarray:
    """Return a random state of ``description`` (integer features for a discrete domain)."""
    lo, hi = description.min_state, description.max_state
    if description is DISCRETE:
        return rng.integers(lo.astype(int), hi.astype(int) + 1).astype(np.float64)
    return lo + rng.random(lo.size) * (hi - lo)


def _step(
    description: EnvDescription, state: np.ndarray, action: int, rng: np.random.Generator
) -> tuple[float, np.ndarray, bool]:
    """Return a made-up transition: ``(reward, next state, terminal)``.

    Each action moves one feature by a step (one unit, or a tenth of the feature's range),
    within the bounds, so that the trees find splits and the search finds different values.
    """
    lo, hi = description.min_state, description.max_state
    feature = action % lo.size
    step = 1.0 if description is DISCRETE else 0.1 * (hi[feature] - lo[feature])
    nxt = state.copy()
    nxt[feature] = np.clip(nxt[feature] + (step if action % 2 else -step), lo[feature],
                           hi[feature])
    reward = -float(np.abs(nxt - lo).sum()) * description.reward_range / (
        1.0 + float((hi - lo).sum()))
    terminal = description.episodic and bool(rng.random() < 0.1)
    return reward, nxt, terminal


def _experiences(description: EnvDescription, n: int, seed: int = 0) -> list[Experience]:
    """Return ``n`` made-up experiences of ``description`` (see :func:`_step`)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        state = _state(description, rng)
        action = i % description.num_actions
        reward, nxt, terminal = _step(description, state, action, rng)
        out.append(Experience(state, action, reward, nxt, terminal))
    return out


def _histories(n: int, k: int, num_actions: int) -> list[tuple[int, ...]]:
    """Return ``n`` action histories of up to ``k`` actions (shorter ones first)."""
    return [tuple((i + j) % num_actions for j in range(min(i, k))) for i in range(n)]


def _drive(agent: Agent, description: EnvDescription, steps: int, seed: int = 0) -> None:
    """Act ``steps`` steps in the made-up domain, then end the episode, and close ``agent``.

    The first action is planned on the untrained model (as the agent node's first state
    may be), then the agent is seeded and learns from each step.
    """
    rng = np.random.default_rng(seed)
    try:
        state = _state(description, rng)
        action = agent.first_action(state)
        agent.seed_with(_experiences(description, 10, seed))
        for _ in range(steps):
            reward, state, terminal = _step(description, state, action, rng)
            if terminal:
                agent.last_action(reward)
                action = agent.first_action(_state(description, rng))
            else:
                action = agent.next_action(reward, state)
        reward, state, _ = _step(description, state, action, rng)
        if description.episodic:
            agent.last_action(reward)
        else:
            agent.truncate(reward, state)
    finally:
        agent.close()


def _trained(description: EnvDescription, learner: str, *, history: int = 0, n: int = 40,
             **options: object) -> FactoredModel:
    """Return a factored model trained on ``n`` made-up experiences, in two batches."""
    model = FactoredModel(description, learner=learner, history=history, seed=0, **options)
    experiences = _experiences(description, n)
    histories = _histories(n, history, description.num_actions)
    half = n // 2
    model.update(experiences[:half], histories[:half])
    for e, h in zip(experiences[half:], histories[half:], strict=True):  # one at a time
        model.update([e], [h])
    return model


def _ask(model: FactoredModel, description: EnvDescription, history: int = 0) -> None:
    """Query ``model`` (Python and packed queries) and its forests at one state."""
    state = _experiences(description, 1, seed=1)[0].state
    past = tuple(range(min(history, description.num_actions)))
    for action in range(description.num_actions):
        model.query(state, action, past)
        x = model.inputs(state, action, past)
        query_packed(model.packed, x)
    for forest in model.forests:
        forest.predict(x)
        forest.confidence(x)


def warm_c45() -> None:
    """Train and query C4.5 forests (the release's tree model), with and without history."""
    for history, options in ((0, {}), (1, {}), (0, {"n_trees": 1})):
        model = _trained(DISCRETE, "c45", history=history, **options)
        _ask(model, DISCRETE, history)


def warm_m5() -> None:
    """Train and query M5 forests (m5tree), with the car's history of 2 actions and without."""
    for description, history in ((CONTINUOUS, 2), (EPISODIC, 0)):
        _ask(_trained(description, "m5", history=history), description, history)


def warm_other_trees() -> None:
    """Train and query the other learners: stump, linear splits, M5 with subtree features."""
    for learner in ("stump", "linear_splits", "m5subtree"):
        description = DISCRETE if learner == "stump" else CONTINUOUS
        _ask(_trained(description, learner), description)


def warm_combinations() -> None:
    """Train and query forests in every combination (average, best, weighted, separate)."""
    for combination in Combination:
        for description, learner in ((DISCRETE, "c45"), (EPISODIC, "m5")):
            _ask(_trained(description, learner, combination=combination), description)


def warm_exploration() -> None:
    """Query the exploration wrapper in every mode that adds a bonus."""
    base = _trained(DISCRETE, "c45")
    experiences = _experiences(DISCRETE, 10, seed=2)
    for mode in BONUS_MODES:
        options = {"qmax": 200.0} if mode == "unknown" else {"n": 1.0}
        if mode == "variancenovelty":
            options["v"] = 1.0
        model = ExplorationModel(base.copy(), mode, min_state=DISCRETE.min_state,
                                 max_state=DISCRETE.max_state, **options)
        model.update(experiences)
        for action in range(DISCRETE.num_actions):
            model.query(experiences[0].state, action)
            model.novelty(experiences[0].state, action)


def _plan(model: Model, description: EnvDescription, *, history: int = 0,
          discretizer: Discretizer | None = None, delayed: bool = False) -> None:
    """Run a few UCT rollouts, by rollout count and by clock, on ``model``."""
    for max_time in (None, 0.01):
        uct = UCT(description.num_actions, reward_range=description.reward_range,
                  max_rollouts=20, max_time=max_time, discretizer=discretizer,
                  history=history, delayed=delayed, max_depth=20, seed=0)
        uct.set_model(model)
        state = _experiences(description, 1, seed=3)[0].state
        past = tuple(range(history))
        uct.best_action(state, past)
        uct.search(state, past, 5)
        uct.plan_on_new_model()
        uct.best_action(state, past)
        uct.counts(state, past)


def warm_uct() -> None:
    """Search with UCT on packed forests: bare, wrapped for exploration, on a grid, delayed."""
    discrete = _trained(DISCRETE, "c45")
    _plan(discrete, DISCRETE)
    _plan(ExplorationModel(discrete, "unknown", min_state=DISCRETE.min_state,
                           max_state=DISCRETE.max_state, qmax=200.0), DISCRETE)
    grid = Discretizer(CONTINUOUS.min_state, CONTINUOUS.max_state,
                       [int(b) for b in CAR_BINS.split(",")])
    continuous = _trained(CONTINUOUS, "m5", history=2)
    _plan(continuous, CONTINUOUS, history=2, discretizer=grid)
    _plan(continuous, CONTINUOUS, history=2, discretizer=grid, delayed=True)
    _plan(FactoredModel(DISCRETE, seed=0), DISCRETE)  # untrained: nothing packed yet


def warm_realtime() -> None:
    """Run the real-time planner (paralleluct): TEXPLORE, and the car agent of the demo."""
    _drive(make_agent("texplore", DISCRETE, rollouts=10, seed=0), DISCRETE, 5)
    _drive(make_agent("texplore", DISCRETE, explore="unknown", rollouts=10, seed=0),
           DISCRETE, 5)
    car = {"model": "m5tree", "history": 2, "bins": CAR_BINS, "seed": 0}
    _drive(make_agent("texplore", CONTINUOUS, rollouts=10, **car), CONTINUOUS, 5)
    _drive(make_agent("texplore", CONTINUOUS, actrate=50.0, immediate=True, **car),
           CONTINUOUS, 5)
    _drive(make_agent("texplore", EPISODIC, nstates=10, rollouts=10, seed=0), EPISODIC, 5)


def warm_sequential() -> None:
    """Run the model-based agent with UCT in the acting thread (uct, delayeduct)."""
    for planner in ("uct", "delayeduct"):
        _drive(make_agent("texplore", CONTINUOUS, model="m5tree", history=2, bins=CAR_BINS,
                          planner=planner, rollouts=10, seed=0), CONTINUOUS, 5)
    _drive(make_agent("modelbased", DISCRETE, planner="uct", rollouts=10, seed=0), DISCRETE, 5)


def warm_tabular() -> None:
    """Run R-MAX with value iteration, policy iteration, sweeping, MBS and UCT."""
    for planner in ("vi", "pi", "sweeping"):
        _drive(make_agent("rmax", DISCRETE, planner=planner, seed=0), DISCRETE, 5)
    _drive(make_agent("rmax", EPISODIC, nstates=10, seed=0), EPISODIC, 5)
    _drive(make_agent("rmax", DISCRETE, planner="mbs", history=1, seed=0), DISCRETE, 5)
    _drive(make_agent("rmax", DISCRETE, planner="uct", rollouts=10, seed=0), DISCRETE, 5)
    _drive(make_agent("modelbased", DISCRETE, planner="vi", seed=0), DISCRETE, 5)


def warm_model_free() -> None:
    """Run the tabular agents: Q-learning, Sarsa, Dyna (exact states and on a grid)."""
    for name in ("qlearner", "sarsa", "dyna"):
        _drive(make_agent(name, DISCRETE, seed=0), DISCRETE, 5)
        _drive(make_agent(name, EPISODIC, nstates=10, seed=0), EPISODIC, 5)


#: The stages in their order: (name, label of the progress line, function). The trees
#: come first: the later stages reuse their compiled code.
STAGES: tuple[tuple[str, str, Callable[[], None]], ...] = (
    ("c45", "C4.5 forests (update, query, packed query)", warm_c45),
    ("m5", "M5 forests (update, query, packed query; a history of 2)", warm_m5),
    ("learners", "the other tree learners (stump, linear splits, M5 subtree)",
     warm_other_trees),
    ("combinations", "forest combinations (average, best, weighted, separate)",
     warm_combinations),
    ("exploration", "exploration bonuses (" + ", ".join(BONUS_MODES) + ")", warm_exploration),
    ("uct", "UCT search (packed forests, exploration, grid, history)", warm_uct),
    ("realtime", "real-time parallel UCT (texplore, the car agent)", warm_realtime),
    ("sequential", "UCT in the acting thread (uct, delayeduct)", warm_sequential),
    ("tabular", "R-MAX and the tabular planners (vi, pi, sweeping, mbs)", warm_tabular),
    ("modelfree", "Q-learning, Sarsa and Dyna", warm_model_free),
)


#: The stages each agent's code needs (by registry name; the others need none).
TREE_STAGES = ("c45", "m5", "learners", "combinations", "exploration", "uct", "realtime",
               "sequential")
AGENT_STAGES: dict[str, tuple[str, ...]] = {
    "qlearner": ("modelfree",), "sarsa": ("modelfree",), "dyna": ("modelfree",),
    "rmax": ("tabular", "uct"), "modelbased": TREE_STAGES, "texplore": TREE_STAGES,
}
#: The agent node's warm-up acts at least this fast (Hz): a slow ``actrate`` compiles nothing
#: more, it only waits longer for each action.
WARM_UP_ACTRATE = 50.0


def warm_up_agent(name: str, options: Mapping[str, Any]) -> float:
    """Compile (or load from numba's cache) agent ``name``'s code; return the seconds taken.

    Runs the stages of :data:`AGENT_STAGES` for ``name``, then drives the agent built with
    ``options`` for a few steps on a made-up domain (5 actions, as many features as ``bins``
    lists, else 4: compiled code depends on the argument types, not on the sizes), with
    ``actrate`` raised to :data:`WARM_UP_ACTRATE`. An agent that loads a file when it is
    built is not driven.

    Raises:
        ValueError, TypeError: for options :func:`rl_agent.registry.make_agent` rejects.
    """
    start = time.perf_counter()
    for stage, _, run in STAGES:
        if stage in AGENT_STAGES.get(name, ()):
            run()
    if not AGENTS[name].file_option:
        bins = str(options.get("bins", ""))
        features = len(bins.split(",")) if bins else CONTINUOUS.num_states
        description = EnvDescription(5, np.zeros(features), np.full(features, 10.0), 0.0,
                                     120.0, False, True, "warm-up stand-in")
        chosen = {**options, "seed": 0}
        if "actrate" in chosen:
            chosen["actrate"] = max(float(chosen["actrate"]), WARM_UP_ACTRATE)
        _drive(make_agent(name, description, **chosen), description, 5)
    return time.perf_counter() - start


def warm_up(names: Sequence[str] | None = None, *, out: TextIO | None = None) -> float:
    """Run the stages ``names`` (None: all), printing one line per stage; return seconds.

    Raises:
        ValueError: for an unknown stage name (the message lists the valid ones).
        Exception: whatever a stage raises (it is reported on ``out`` first).
    """
    out = sys.stderr if out is None else out
    known = [name for name, _, _ in STAGES]
    unknown = [name for name in names or () if name not in known]
    if unknown:
        raise ValueError(f"unknown stage {unknown[0]!r}; valid stages: {', '.join(known)}")
    start = time.perf_counter()
    for name, label, run in STAGES:
        if names and name not in names:
            continue
        began = time.perf_counter()
        out.write(f"[warm-up] compiling {label} ...")
        out.flush()
        try:
            run()
        except BaseException:
            out.write(f" failed after {time.perf_counter() - began:.1f} s\n")
            out.flush()
            raise
        out.write(f" {time.perf_counter() - began:.1f} s\n")
        out.flush()
    total = time.perf_counter() - start
    out.write(f"[warm-up] done in {total:.1f} s\n")
    out.flush()
    return total


def main(argv: Sequence[str] | None = None) -> int:
    """Run the warm-up from the command line; return the exit code (0 done, 1 failed)."""
    parser = argparse.ArgumentParser(
        prog="python -m rl_agent.warmup",
        description="Compile the agents' numba code (or load it from numba's cache) by "
        "running every compiled code path once on tiny inputs; scripts/env.sh runs it "
        "after each build. One line per stage on stderr.",
        epilog="Exit codes: 0 done, 1 a stage failed, 2 bad arguments.",
    )
    parser.add_argument("--stage", action="append", metavar="NAME",
                        choices=[name for name, _, _ in STAGES],
                        help="run only this stage (repeatable); one of: %(choices)s")
    parser.add_argument("--list", action="store_true", help="list the stages and exit")
    args = parser.parse_args(argv)
    if args.list:
        for name, label, _ in STAGES:
            print(f"{name:14} {label}")
        return 0
    try:
        warm_up(args.stage)
    except Exception as exc:
        traceback.print_exc()
        print(f"[warm-up] error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
