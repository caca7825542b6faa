"""The save directory: crash-safe experience log, snapshots, resume into a fresh agent."""

import json
import struct
import zlib

import numpy as np
import pytest

from rl_agent.agents.persistence import SaveDirectory
from rl_agent.registry import make_agent
from rl_common import EnvDescription, Experience

DESC = EnvDescription(
    num_actions=3,
    min_state=np.zeros(2),
    max_state=np.full(2, 4.0),
    max_reward=1.0,
    reward_range=2.0,
    episodic=True,
    stochastic=False,
    title="grid",
)
OPTIONS = {"alpha": 0.5, "seed": 3}


def experiences(count, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        state = rng.integers(0, 5, 2).astype(float)
        nxt = np.clip(state + rng.integers(-1, 2, 2), 0, 4).astype(float)
        out.append(Experience(state, int(rng.integers(3)), float(rng.uniform(-1, 1)), nxt,
                              i % 7 == 6))
    return out


def q_values(agent, tmp_path, name):
    path = tmp_path / name
    agent.save(path)
    with np.load(path) as archive:
        return {k: archive[k] for k in archive.files if k != "header"}


def test_log_survives_reopening_and_keeps_order_and_kinds(tmp_path):
    exps = experiences(20)
    store = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
    for i, e in enumerate(exps):
        store.append(e, seed=i < 3)
    store.close()
    again = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
    assert [r.seed for r in again.records] == [True] * 3 + [False] * 17
    assert all(r.history == () for r in again.records)
    for (got, _, _), want in zip(again.records, exps, strict=True):
        assert got.state.tolist() == want.state.tolist() and got.action == want.action
        assert got.reward == want.reward and got.terminal == want.terminal
        assert got.next_state.tolist() == want.next_state.tolist()


@pytest.mark.parametrize("cut", [1, 10, 30])
def test_a_torn_last_record_is_dropped_and_the_log_goes_on(tmp_path, cut):
    exps = experiences(5)
    store = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
    for e in exps:
        store.append(e)
    store.close()
    log = tmp_path / "experiences.log"
    data = log.read_bytes()
    log.write_bytes(data[:-cut])  # a kill -9 in the middle of the last write
    again = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
    assert len(again.records) == 4
    again.append(exps[4])
    again.close()
    assert log.read_bytes() == data
    assert len(SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC).records) == 5


def test_a_corrupt_record_ends_the_log(tmp_path):
    store = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
    for e in experiences(4):
        store.append(e)
    store.close()
    log = tmp_path / "experiences.log"
    data = bytearray(log.read_bytes())
    data[-5] ^= 0xFF  # the last record's reward or state bits, under its CRC
    log.write_bytes(bytes(data))
    assert len(SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC).records) == 3


@pytest.mark.parametrize(
    "name,options,description,message",
    [
        ("sarsa", OPTIONS, DESC, "agent: 'qlearner' -> 'sarsa'"),
        ("qlearner", {"alpha": 0.1, "seed": 3}, DESC, "options.alpha: 0.5 -> 0.1"),
        ("qlearner", OPTIONS, EnvDescription(4, np.zeros(2), np.full(2, 4.0), 1.0, 2.0, True,
                                             False, "grid"),
         "environment.num_actions: 3 -> 4"),
    ],
)
def test_another_run_in_the_directory_is_refused(tmp_path, name, options, description, message):
    SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC).close()
    with pytest.raises(ValueError, match="holds another run") as info:
        SaveDirectory(tmp_path, name, options, description)
    assert message in str(info.value)
    assert "use another save_path or delete it" in str(info.value)


def test_bad_records_are_refused(tmp_path):
    store = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
    with pytest.raises(ValueError, match="action 3 is out of range"):
        store.append(Experience(np.zeros(2), 3, 0.0, np.zeros(2), False))
    with pytest.raises(ValueError, match="2 features"):
        store.append(Experience(np.zeros(3), 0, 0.0, np.zeros(3), False))
    assert store.records == [] and store.count == 0


def test_restore_without_snapshot_replays_the_whole_log(tmp_path):
    exps = experiences(40)
    learner = make_agent("qlearner", DESC, **OPTIONS)
    store = SaveDirectory(tmp_path / "run", "qlearner", OPTIONS, DESC)
    for e in exps:
        store.append(e)
        learner.seed_with([e])
    store.close()
    fresh = make_agent("qlearner", DESC, **OPTIONS)
    restored = SaveDirectory(tmp_path / "run", "qlearner", OPTIONS, DESC).restore(fresh)
    assert (restored.snapshot, restored.replayed, restored.seeds) == (0, 40, [])
    want, got = q_values(learner, tmp_path, "a.npz"), q_values(fresh, tmp_path, "b.npz")
    assert want.keys() == got.keys() and all(np.array_equal(want[k], got[k]) for k in want)


def test_restore_loads_the_snapshot_then_replays_the_rest(tmp_path):
    exps = experiences(30)
    learner = make_agent("qlearner", DESC, **OPTIONS)
    store = SaveDirectory(tmp_path / "run", "qlearner", OPTIONS, DESC)
    for i, e in enumerate(exps):
        store.append(e, seed=i < 2)
        learner.seed_with([e])
        if i in (9, 19):
            assert store.save(learner)
    assert [n for n, _ in store.snapshots()] == [20]  # the older one is gone
    store.close()
    fresh = make_agent("qlearner", DESC, **OPTIONS)
    restored = SaveDirectory(tmp_path / "run", "qlearner", OPTIONS, DESC).restore(fresh)
    assert (restored.snapshot, restored.replayed, len(restored.seeds)) == (20, 10, 2)
    want, got = q_values(learner, tmp_path, "a.npz"), q_values(fresh, tmp_path, "b.npz")
    assert all(np.array_equal(want[k], got[k]) for k in want)


def test_a_snapshot_ahead_of_its_log_is_skipped(tmp_path):
    learner = make_agent("qlearner", DESC, **OPTIONS)
    store = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
    for e in experiences(6):
        store.append(e)
        learner.seed_with([e])
    store.save(learner)
    store.close()
    (tmp_path / "experiences.log").unlink()
    fresh = make_agent("qlearner", DESC, **OPTIONS)
    restored = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC).restore(fresh)
    assert (restored.snapshot, restored.replayed) == (0, 0)


def test_an_agent_without_learned_state_has_only_the_log(tmp_path):
    agent = make_agent("random", DESC, seed=1)
    store = SaveDirectory(tmp_path, "random", {"seed": 1}, DESC)
    store.append(experiences(1)[0])
    assert not store.save(agent) and store.snapshots() == []
    assert json.loads((tmp_path / "run.json").read_text())["agent"] == "random"


def run_and_log(agent, store: SaveDirectory, steps: int) -> None:
    """Act ``steps`` steps on a 1-D line and log what the agent learnt, as the node does."""
    state = np.zeros(1)
    agent.first_action(state)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        nxt = np.clip(state + rng.integers(-1, 2, 1), 0, 4).astype(float)
        learnt = agent.learnt_count
        agent.next_action(-1.0, nxt)
        for experience, history in agent.learnt_since(learnt):
            store.append(experience, history=history)
        state = nxt
    store.close()


def test_the_log_keeps_histories_and_the_resume_learns_with_them(tmp_path):
    # texplore with 2 past actions in the model's inputs: a resume that dropped them would
    # train another model (the saved agents' histories would differ)
    desc = EnvDescription(3, np.zeros(1), np.full(1, 4.0), 1.0, 2.0, True, False, "line")
    options = {"history": 2, "rollouts": 5, "seed": 4}
    agent = make_agent("texplore", desc, **options)
    run_and_log(agent, SaveDirectory(tmp_path / "run", "texplore", options, desc, history=2), 12)
    again = SaveDirectory(tmp_path / "run", "texplore", options, desc, history=2)
    assert [r.history for r in again.records] == [h for _, h in agent._log]  # noqa: SLF001
    assert max(len(r.history) for r in again.records) == 2
    fresh = make_agent("texplore", desc, **options)
    again.restore(fresh)
    want = q_values(agent, tmp_path, "a.npz")
    got = q_values(fresh, tmp_path, "b.npz")
    assert np.array_equal(want["histories"], got["histories"])
    assert np.array_equal(want["states"], got["states"])
    with pytest.raises(ValueError, match="1 features and a history of 2 actions; this agent "
                                         "needs 1 and 0"):
        SaveDirectory(tmp_path / "run", "texplore", options, desc)  # k = 0: another log
    agent.close()
    fresh.close()


def test_a_resume_with_a_known_delay_learns_the_actions_that_took_effect(tmp_path):
    # MBS relabels each experience with the action sent `delay` steps before and learns
    # nothing in an episode's first `delay` steps: the log keeps what was learnt, so the
    # resumed model is trained on the same experiences (not on the actions as sent)
    desc = EnvDescription(3, np.zeros(1), np.full(1, 4.0), 1.0, 2.0, True, False, "line")
    options = {"planner": "mbs", "model": "tabular", "history": 2, "seed": 4}
    agent = make_agent("modelbased", desc, **options)
    run_and_log(agent, SaveDirectory(tmp_path / "run", "modelbased", options, desc), 12)
    again = SaveDirectory(tmp_path / "run", "modelbased", options, desc)
    assert len(again.records) == 10  # 12 steps, the first 2 taught nothing
    fresh = make_agent("modelbased", desc, **options)
    again.restore(fresh)
    want = q_values(agent, tmp_path, "a.npz")
    got = q_values(fresh, tmp_path, "b.npz")
    for key in ("states", "actions", "next_states"):
        assert np.array_equal(want[key], got[key])


def test_a_log_of_the_first_format_is_read_and_a_foreign_file_refused(tmp_path):
    e = experiences(1)[0]
    body = struct.pack("<Bid2d2d", 0, e.action, e.reward, *e.state, *e.next_state)
    (tmp_path / "experiences.log").write_bytes(
        struct.pack("<8sI", b"TXPLOG01", 2) + body + struct.pack("<I", zlib.crc32(body)))
    (record,) = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC).records
    assert record.experience.state.tolist() == e.state.tolist() and record.history == ()
    (tmp_path / "experiences.log").write_bytes(b"not a log of experiences")
    with pytest.raises(ValueError, match="is not an experience log"):
        SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)


def test_the_episodes_ended_are_kept_and_resumed(tmp_path):
    store = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
    assert store.episodes == 0
    for number in (1, 2, 3):
        store.end_episode(number)
    store.close()
    again = SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
    assert again.episodes == 3
    (tmp_path / "episodes.json").write_text("[3]")
    with pytest.raises(ValueError, match="episodes.json' is not an episode count"):
        SaveDirectory(tmp_path, "qlearner", OPTIONS, DESC)
