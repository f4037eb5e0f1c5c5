"""The replay ring buffer: wrap-around, per-shard layout, and sampling from the filled part only."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.agents import replay

OBS = 3


def transitions(ids) -> replay.Transition:
    """One transition per id, every field a function of its id (ids start at 1: unfilled rows are 0)."""
    ids = jnp.asarray(ids, jnp.float32)
    return replay.Transition(obs=ids[:, None] * jnp.ones(OBS), action=-ids[:, None], reward=ids,
                             discount=jnp.ones_like(ids), next_obs=ids[:, None] + 0.5 * jnp.ones(OBS))


def empty(capacity: int, shards: int) -> replay.ReplayBuffer:
    return replay.init(jax.tree.map(lambda x: x[0], transitions([1])), capacity, shards)


def fill(buffer: replay.ReplayBuffer, batches: list[int]) -> tuple[replay.ReplayBuffer, list[np.ndarray]]:
    """Add batches of the given sizes, ids 1, 2, ... in order; returns the buffer and each batch's ids."""
    add = jax.jit(replay.add)
    added, next_id = [], 1
    for n in batches:
        ids = np.arange(next_id, next_id + n)
        buffer, next_id = add(buffer, transitions(ids)), next_id + n
        added.append(ids)
    return buffer, added


def expected_shards(added: list[np.ndarray], shards: int, per_shard: int) -> np.ndarray:
    """The ring's contents, simulated insert by insert: (shards, per_shard) ids, 0 where unfilled."""
    store, position = np.zeros((shards, per_shard)), 0
    for ids in added:
        for shard, part in enumerate(ids.reshape(shards, -1)):  # a batch's rows are split shard by shard
            for k, i in enumerate(part):
                store[shard, (position + k) % per_shard] = i
        position = (position + len(ids) // shards) % per_shard
    return store


def check_contents(buffer, store):
    data = jax.tree.map(np.asarray, buffer.data)
    np.testing.assert_array_equal(data.reward, store)
    np.testing.assert_array_equal(data.action[..., 0], -store)
    np.testing.assert_array_equal(data.obs, np.repeat(store[..., None], OBS, -1))
    np.testing.assert_array_equal(data.next_obs, np.where(store[..., None] > 0, store[..., None] + 0.5, 0.0)
                                  * np.ones(OBS))


@pytest.mark.parametrize("shards", [1, 2, 4])
def test_ring_wraps_and_overwrites_the_oldest(shards):
    per_shard = 8
    buffer = empty(per_shard * shards, shards)
    assert buffer.capacity == per_shard * shards
    # Batches of 3 per shard: the 3rd insert wraps (9 > 8), the 6th lands exactly at the end.
    sizes = [3 * shards] * 6
    for inserts in range(1, len(sizes) + 1):
        partial, added = fill(buffer, sizes[:inserts])
        check_contents(partial, expected_shards(added, shards, per_shard))
        assert int(partial.position) == (3 * inserts) % per_shard
        assert int(partial.size) == min(3 * inserts, per_shard)
    # After 18 per shard, only the newest 8 of each shard are left: ids of inserts 4..6, the oldest gone.
    store = np.asarray(partial.data.reward)
    newest = np.concatenate(added[-3:]).reshape(3, shards, 3).transpose(1, 0, 2).reshape(shards, -1)[:, -per_shard:]
    for shard in range(shards):
        assert set(store[shard]) == set(newest[shard])


@pytest.mark.parametrize("shards", [1, 2])
def test_sample_draws_only_filled_rows_and_all_of_them(shards):
    per_shard, draws = 16, 4096
    buffer = empty(per_shard * shards, shards)
    sample = jax.jit(replay.sample, static_argnums=2)
    # 5 of 16 rows per shard filled, then exactly full, then wrapped (ids overwritten).
    for sizes in ([5 * shards], [5 * shards, 11 * shards], [5 * shards, 11 * shards, 7 * shards]):
        filled, added = fill(buffer, sizes)
        store = expected_shards(added, shards, per_shard)
        got = jax.tree.map(np.asarray, sample(filled, jax.random.PRNGKey(len(sizes)), draws))
        assert got.reward.shape == (draws,) and got.obs.shape == (draws, OBS)
        # Whole transitions, never a zero (unfilled) row.
        assert np.all(got.reward > 0)
        np.testing.assert_array_equal(got.obs, np.repeat(got.reward[:, None], OBS, -1))
        np.testing.assert_array_equal(got.action[:, 0], -got.reward)
        np.testing.assert_array_equal(got.next_obs, got.obs + 0.5)
        # The same number from each shard, from that shard's own filled rows, and every one of them.
        for shard, drawn in enumerate(got.reward.reshape(shards, -1)):
            present = set(store[shard][store[shard] > 0])
            assert set(drawn) == present, (shard, sorted(present - set(drawn)), sorted(set(drawn) - present))
            # Roughly uniform: each of the n filled rows drawn about draws / (shards n) times.
            counts = np.unique(drawn, return_counts=True)[1]
            mean = len(drawn) / len(present)
            assert counts.min() > 0.5 * mean and counts.max() < 1.5 * mean


@pytest.mark.parametrize("prioritized", [False, True])
def test_invalid_rows_are_dropped_not_duplicated(prioritized):
    """Rows 2 and 4 of 6 are invalid: rows 1, 3, 5, 6 enter in order at the ring position, the ring
    advances by 4, and the next batch overwrites the two slots the invalid rows left."""
    buffer = replay.init(jax.tree.map(lambda x: x[0], transitions([1])), 8, 1, prioritized=prioritized)
    add = jax.jit(replay.add)
    buffer = add(buffer, transitions([1, 2, 3, 4, 5, 6]), jnp.array([True, False, True, False, True, True]))
    np.testing.assert_array_equal(np.asarray(buffer.data.reward[0]), [1, 3, 5, 6, 0, 0, 0, 0])
    assert int(buffer.size) == 4 and int(buffer.position) == 4
    if prioritized:  # only the entered rows get the top priority; the others stay unsampleable
        from navjax.agents import sumtree

        np.testing.assert_array_equal(np.asarray(sumtree.priorities(buffer.priorities[0], 8)), [1, 1, 1, 1, 0, 0, 0, 0])
    buffer = add(buffer, transitions([7, 8]), jnp.array([True, True]))
    np.testing.assert_array_equal(np.asarray(buffer.data.reward[0]), [1, 3, 5, 6, 7, 8, 0, 0])
    buffer = add(buffer, transitions([9, 10]), jnp.array([False, False]))  # nothing valid: nothing changes
    assert int(buffer.size) == 6 and int(buffer.position) == 6
    sampled = replay.sample(buffer, jax.random.PRNGKey(0), 64).reward
    assert set(np.asarray(sampled).tolist()) <= {1, 3, 5, 6, 7, 8}


def test_invalid_rows_with_two_shards_advance_by_the_smaller_count():
    """Shard 0 gets rows 1-3 with row 2 invalid, shard 1 rows 4-6 all valid: both advance by 2, so
    shard 1 drops its last valid row (6) rather than shard 0 duplicating one."""
    buffer = empty(8, 2)
    buffer = jax.jit(replay.add)(buffer, transitions([1, 2, 3, 4, 5, 6]),
                                 jnp.array([True, False, True, True, True, True]))
    np.testing.assert_array_equal(np.asarray(buffer.data.reward), [[1, 3, 0, 0], [4, 5, 0, 0]])
    assert int(buffer.size) == 2 and int(buffer.position) == 2
