"""Replay buffer: layout, next observations at episode boundaries, HER, memory."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from minisac.buffer import GoalLayout, ReplayBuffer

torch.set_num_threads(1)


def fill(buffer, n_steps, obs_dim, act_dim, seed=0, p_end=0.1, p_terminal=0.5):
    """Add a random stream of episodes; return the naive list of stored transitions."""
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal(obs_dim).astype(np.float32)
    naive = []
    for _ in range(n_steps):
        action = rng.uniform(-1, 1, act_dim).astype(np.float32)
        next_obs = rng.standard_normal(obs_dim).astype(np.float32)
        reward = float(rng.standard_normal())
        ends = rng.random() < p_end
        terminated = ends and rng.random() < p_terminal
        truncated = ends and not terminated
        buffer.add(obs, action, reward, next_obs, terminated, truncated)
        naive.append((obs, action, np.float32(reward), next_obs, terminated))
        obs = rng.standard_normal(obs_dim).astype(np.float32) if ends else next_obs
    return naive


@pytest.mark.parametrize("n_steps", [7, 10, 23, 50])  # not full, exactly full, wrapped
def test_next_obs_matches_naive_storage_across_boundaries_and_wraparound(n_steps):
    buffer = ReplayBuffer(10, 3, 2)
    naive = fill(buffer, n_steps, 3, 2)
    kept = naive[-10:]
    assert len(buffer) == len(kept)
    idx = np.arange(len(buffer))
    # ring index of the k-th kept transition
    order = [(buffer.ptr - len(kept) + k) % buffer.capacity for k in range(len(kept))]
    nxt = buffer.next_obs_of(np.array(order))
    for k, (obs, action, reward, next_obs, terminated) in enumerate(kept):
        t = order[k]
        np.testing.assert_array_equal(buffer.obs[t], obs)
        np.testing.assert_array_equal(buffer.action[t], action)
        assert buffer.reward[t] == reward
        assert bool(buffer.terminated[t]) == terminated
        np.testing.assert_array_equal(nxt[k], next_obs)
    assert set(buffer.final_obs) <= set(idx.tolist())  # old final observations were dropped


def test_truncation_keeps_bootstrapping_and_the_true_final_observation():
    buffer = ReplayBuffer(8, 2, 1)
    final = np.array([9.0, 9.0], np.float32)
    buffer.add(np.zeros(2), np.zeros(1), 1.0, np.ones(2), False, False)
    buffer.add(np.ones(2), np.zeros(1), 1.0, final, terminated=False, truncated=True)
    buffer.add(np.full(2, 5.0), np.zeros(1), 1.0, np.full(2, 6.0), True, False)
    assert buffer.terminated.tolist()[:3] == [False, False, True]  # truncation bootstraps
    np.testing.assert_array_equal(buffer.next_obs_of(np.array([1]))[0], final)
    np.testing.assert_array_equal(buffer.next_obs_of(np.array([0]))[0], np.ones(2))
    np.testing.assert_array_equal(buffer.next_obs_of(np.array([2]))[0], np.full(2, 6.0))


def test_sampled_batch_is_consistent_float32():
    buffer = ReplayBuffer(50, 4, 2)
    naive = fill(buffer, 40, 4, 2, seed=3)
    lookup = {obs.tobytes(): (a, r, n, d) for obs, a, r, n, d in naive}
    batch = buffer.sample(32, np.random.default_rng(0))
    assert batch.obs.dtype == torch.float32 and batch.obs.shape == (32, 4)
    assert batch.reward.shape == (32,) and batch.terminated.shape == (32,)
    for i in range(32):
        a, r, n, d = lookup[batch.obs[i].numpy().tobytes()]
        np.testing.assert_array_equal(batch.next_obs[i].numpy(), n)
        assert batch.terminated[i].item() == float(d)


def test_state_dict_round_trip():
    buffer = ReplayBuffer(16, 3, 2)
    fill(buffer, 37, 3, 2, seed=1)
    copy = ReplayBuffer(16, 3, 2)
    copy.load_state_dict(buffer.state_dict())
    a = buffer.sample_arrays(64, np.random.default_rng(5))
    b = copy.sample_arrays(64, np.random.default_rng(5))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(8, 3, 2).load_state_dict(buffer.state_dict())


def sparse_reward(achieved, desired, info):
    return (np.linalg.norm(achieved - desired, axis=-1) <= 0.45).astype(np.float64)


def test_her_relabels_with_future_achieved_goals_and_compute_reward():
    layout = GoalLayout(obs_size=2, goal_size=2)
    buffer = ReplayBuffer(200, 6, 2, goal_layout=layout, compute_reward=sparse_reward)
    rng = np.random.default_rng(0)
    episodes = []
    for _ in range(10):
        goal = rng.uniform(-1, 1, 2)
        ag = rng.uniform(-1, 1, 2)
        achieved = [ag]
        for t in range(12):
            nag = ag + rng.normal(0, 0.3, 2)
            o = np.concatenate([ag, ag, goal]).astype(np.float32)
            no = np.concatenate([nag, nag, goal]).astype(np.float32)
            r = sparse_reward(nag, goal, {})
            buffer.add(o, rng.uniform(-1, 1, 2), r, no, False, t == 11)
            ag = nag
            achieved.append(nag)
        episodes.append(np.array(achieved, np.float32))
    arrays = buffer.sample_arrays(4000, np.random.default_rng(1))
    goals = arrays["obs"][:, 4:6]
    np.testing.assert_array_equal(goals, arrays["next_obs"][:, 4:6])
    expected = sparse_reward(arrays["next_obs"][:, 2:4], goals, {}).astype(np.float32)
    np.testing.assert_array_equal(arrays["reward"], expected)
    # the relabelled fraction is about k/(k+1) = 0.8 and goals are future achieved goals
    original = {tuple(np.round(ep_goal, 5)) for ep_goal in buffer.obs[:, 4:6]}
    relabelled = np.array([tuple(np.round(g, 5)) not in original for g in goals])
    assert 0.75 < relabelled.mean() < 0.85
    for i in np.flatnonzero(relabelled)[:200]:
        ep = [e for e in episodes if (np.abs(e - arrays["obs"][i, :2]).max(axis=1) < 1e-6).any()][0]
        t = int(np.flatnonzero(np.abs(ep - arrays["obs"][i, :2]).max(axis=1) < 1e-6)[0])
        future = ep[t + 1 :]
        assert (np.abs(future - goals[i]).max(axis=1) < 1e-6).any()


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(1, 3, 2)
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(4, 3, 2).sample(2, np.random.default_rng(0))
    with pytest.raises(ValueError, match="HER needs"):
        ReplayBuffer(4, 3, 2, goal_layout=GoalLayout(1, 1))


def test_bytes_per_transition_humanoidstandup():
    buffer = ReplayBuffer(10, 348, 17)
    assert buffer.bytes_per_transition == 4 * 348 + 4 * 17 + 4 + 1 + 1 == 1466


MEMORY_SCRIPT = """
import numpy as np
from minisac.buffer import ReplayBuffer
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS"):
            return int(line.split()[1]) * 1024
before = rss()
buffer = ReplayBuffer(1_000_000, 348, 17)
for name in ("obs", "action", "reward", "terminated", "episode_end"):
    getattr(buffer, name).fill(1)  # touch every page
final = np.ones(348, np.float32)
for t in range(0, 1_000_000, 1000):  # one final observation per 1000-step episode
    buffer.final_obs[t] = final.copy()
print(rss(), before)
"""


def test_one_million_humanoidstandup_transitions_fit_in_2_gb():
    out = subprocess.run(
        [sys.executable, "-c", MEMORY_SCRIPT], capture_output=True, text=True, check=True
    )
    rss, before = map(int, out.stdout.split())
    assert rss <= 2 * 1024**3, f"resident {rss / 1e9:.2f} GB"
    assert rss - before >= 1.4e9  # the arrays really are resident
