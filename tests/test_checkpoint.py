"""Checkpointer: a runner state round-trips exactly (networks, optimisers, buffer, RNG keys), actions after
restore are identical, only complete checkpoints count, and a checkpoint of another config or one
truncated or changed on disk is refused with a CheckpointError that says which and where."""

import platform
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp
import pytest

from jaxpursuit import config
from jaxpursuit.experiment import parallel
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.runs.checkpoint import Checkpointer, CheckpointError, release_free_memory
from tests.conftest import TINY_SHAPE


def tiny_setup(*extra: str) -> Setup:
    return Setup.create(config.load([*TINY_SHAPE, "run.dir=unused", *extra]))


@pytest.fixture(scope="module")
def setup():
    """The suite's tiny training shape (conftest's TINY_SHAPE: the programs of the training tests, compiled
    once for all of them) after one chunk, as the training job runs it: (env, agent, init, params, runner),
    where init(key, params) gives the runner's shapes (one seed)."""
    tiny = tiny_setup()
    programs, stage = tiny.programs(), tiny.stages[0]
    params = stage.env_params
    runner = parallel.committed(jax.jit(programs.init)(tiny.keys(), params), None)
    runner, _ = jax.jit(programs.chunk, donate_argnums=0)(runner, params, stage.league, stage.hyper,
                                                          tiny.updates_per_iter())
    return tiny.env, tiny.agent, lambda key, p: programs.init(key[None], p), params, runner


def first(tree):
    """The only seed's part of a tree with a leading seed axis."""
    return jax.tree.map(lambda x: x[0], tree)


def leaves_equal(a, b) -> bool:
    def raw(x):
        return jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x

    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    same = (x.dtype == y.dtype and np.array_equal(np.asarray(raw(x)), np.asarray(raw(y)))
            for x, y in zip(la, lb, strict=True))
    return jax.tree.structure(a) == jax.tree.structure(b) and all(same)


def test_round_trip_is_exact_and_actions_identical(setup, tmp_path):
    env, agent, init, params, runner = setup
    assert int(runner.agent.updates[0]) > 0 and int(runner.buffer.size[0]) == 32
    ckpt = Checkpointer(tmp_path / "ck")
    ckpt.save(5, runner, {"chunk": 5, "stages": [{"name": "I"}]})
    restored, meta = ckpt.restore(jax.eval_shape(init, jax.random.key(0), params))
    assert meta == {"chunk": 5, "stages": [{"name": "I"}]}
    assert leaves_equal(restored, runner)
    assert jnp.issubdtype(restored.key.dtype, jax.dtypes.prng_key)
    obs, actor, restored_actor = runner.obs[0], first(runner.agent.actor_params), first(restored.agent.actor_params)
    np.testing.assert_array_equal(agent.deterministic_action(restored_actor, obs),
                                  agent.deterministic_action(actor, obs))
    k = jax.random.key(9)
    np.testing.assert_array_equal(agent.sample_action(restored_actor, obs, k)[0], agent.sample_action(actor, obs, k)[0])
    ckpt.close()


def test_latest_and_keep(setup, tmp_path):
    _, _, init, params, runner = setup
    ckpt = Checkpointer(tmp_path / "ck", keep=2)
    assert ckpt.latest_step() is None
    with pytest.raises(FileNotFoundError):
        ckpt.restore(runner)
    small = runner.replace(buffer=None)  # a checkpoint without the buffer
    for step in (1, 2, 3):
        ckpt.save(step, small, {"chunk": step})
    assert ckpt.latest_step() == 3
    assert sorted(int(p.name) for p in (tmp_path / "ck").iterdir() if p.name.isdigit()) == [2, 3]
    # A directory left by a save that never finished is not a checkpoint.
    (tmp_path / "ck" / "4.orbax-checkpoint-tmp-123").mkdir()
    assert Checkpointer(tmp_path / "ck").latest_step() == 3
    restored, meta = Checkpointer(tmp_path / "ck").restore(small, 2)
    assert meta["chunk"] == 2 and restored.buffer is None and leaves_equal(restored.agent, runner.agent)


def test_a_checkpoint_of_another_config_is_refused_naming_the_first_differing_array(setup, tmp_path):
    env, _, init, params, runner = setup
    ckpt = Checkpointer(tmp_path / "ck")
    ckpt.save(1, runner, {"chunk": 1})
    for other in (tiny_setup("sac.hidden=[32,16]"), tiny_setup("env.obs_mode=paper")):
        with pytest.raises(CheckpointError, match=r"ck/1 was written by another config: \S+ is float32\[\d"):
            ckpt.restore(other.runner_shapes)
    with pytest.raises(CheckpointError, match=r"another config: it lacks buffer\.\S+ \(\d+ missing"):
        ckpt.save(2, runner.replace(buffer=None), {"chunk": 2})  # saved without the buffer, restored with it
        ckpt.restore(jax.eval_shape(init, jax.random.key(0), params))
    ckpt.close()


def _data_files(step_dir):
    """The files of orbax's array store (ocdbt.process_<i>/d/<hash>). Which arrays land in which file
    varies from save to save, and some hold superseded index nodes that a read never opens, so the
    damage goes to every one of them."""
    files = sorted((step_dir / "state").glob("ocdbt.process_*/d/*"))
    assert files, f"no data files under {step_dir}: orbax's layout changed, the damage would miss"
    return files


def flip_bits(step_dir):
    """One bit flipped at a quarter, half and three quarters of every data file: a single place can
    fall in bytes no read touches (a superseded node), and then the damage would go unseen."""
    for f in _data_files(step_dir):
        data = bytearray(f.read_bytes())
        for i in {len(data) // 4, len(data) // 2, 3 * len(data) // 4}:
            data[i] ^= 0x10
        f.write_bytes(bytes(data))


def _truncate(step_dir):
    for f in _data_files(step_dir):
        with open(f, "r+b") as h:
            h.truncate(f.stat().st_size // 2)


def _cut_metadata(step_dir):
    f = step_dir / "state" / "_METADATA"
    f.write_text(f.read_text()[: f.stat().st_size // 2])


@pytest.mark.parametrize("damage", [_truncate, flip_bits, _cut_metadata,
                                    lambda d: shutil.rmtree(d / "state")], ids=["truncated", "bit", "meta", "gone"])
def test_a_truncated_or_changed_checkpoint_is_refused_pointing_at_the_one_before(setup, tmp_path, damage):
    _, _, init, params, runner = setup
    ckpt = Checkpointer(tmp_path / "ck")
    for step in (1, 2):
        ckpt.save(step, runner, {"chunk": step})
    ckpt.close()
    damage(tmp_path / "ck" / "2")
    ckpt = Checkpointer(tmp_path / "ck")  # a fresh reader, as a resumed run's (the writer's may cache what it wrote)
    template = jax.eval_shape(init, jax.random.key(0), params)
    with pytest.raises(CheckpointError, match=r"ck/2 is truncated or corrupted \(.+\); delete \S+ck/2 to resume "
                                              r"from the checkpoint before it \(\S+ck/1\)$"):
        ckpt.restore(template)
    restored, _ = ckpt.restore(template, 1)  # the one before is untouched
    assert leaves_equal(restored, runner)
    ckpt.close()


def rss_mb() -> float:
    line = next(x for x in Path("/proc/self/status").read_text().splitlines() if x.startswith("VmRSS:"))
    return int(line.split()[1]) / 1024


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
                    reason="malloc_trim is glibc's (elsewhere release_free_memory returns False)")
def test_a_save_gives_the_freed_heap_back_to_the_os(setup, tmp_path):
    # ~200 MB of malloc'd blocks freed except every 50th: glibc cannot shrink such a heap from its top,
    # so without malloc_trim the process keeps it resident, as it kept what orbax's saves freed
    blocks = [bytes(2048) for _ in range(100_000)]
    kept = blocks[::50]
    del blocks
    before = rss_mb()
    ckpt = Checkpointer(tmp_path / "c")
    ckpt.save(1, setup[4], {"chunk": 1})
    ckpt.close()
    assert before - rss_mb() > 100, (before, rss_mb())
    assert release_free_memory() and len(kept) == 2000


def test_only_a_failed_read_or_checksum_is_called_damage(setup, tmp_path, monkeypatch):
    """Out of memory, a template or sharding bug propagate as they are; a read that may be transient is a
    CheckpointError that does not advise deleting anything; only damage says "delete"."""
    _, _, init, params, runner = setup
    ckpt = Checkpointer(tmp_path / "ck")
    ckpt.save(1, runner, {"chunk": 1})
    template = jax.eval_shape(init, jax.random.key(0), params)
    manager = ocp.CheckpointManager  # orbax failing underneath, as each error would arrive

    def failing(error):
        def restore(*args, **kwargs):
            raise error
        return restore

    for error in (MemoryError("out of memory"), TypeError("bad template"),
                  ValueError("RESOURCE_EXHAUSTED: Out of memory allocating 74 MB")):
        monkeypatch.setattr(manager, "restore", failing(error))
        with pytest.raises(type(error), match=str(error)):
            ckpt.restore(template)
    monkeypatch.setattr(manager, "restore", failing(ValueError(
        'UNAVAILABLE: Error reading "a/0" in OCDBT database at local file "/x/": [OS error: Input/output error]')))
    with pytest.raises(CheckpointError, match="could not be read.*this need not be damage: it was left as it is") as e:
        ckpt.restore(template)
    assert "delete" not in str(e.value)
    monkeypatch.setattr(manager, "restore", failing(ValueError(
        'OUT_OF_RANGE: Error reading "a/0" in OCDBT database at local file "/x/": Requested byte range')))
    with pytest.raises(CheckpointError, match="truncated or corrupted.*no earlier checkpoint is left"):
        ckpt.restore(template)
    ckpt.close()


def test_a_partial_restore_reads_the_part_asked_for(setup, tmp_path):
    _, _, init, params, runner = setup
    ckpt = Checkpointer(tmp_path / "ck")
    ckpt.save(3, {"runner": runner, "opponent": runner.agent.actor_params}, {"chunk": 3})
    shapes = jax.eval_shape(init, jax.random.key(0), params)
    template = {"runner": {"agent": {"actor_params": shapes.agent.actor_params}}}
    part, meta = ckpt.restore(template, partial=True)
    assert meta == {"chunk": 3}
    assert jax.tree.structure(part) == jax.tree.structure(template)  # the actor alone: no buffer, no critics
    assert leaves_equal(jax.tree.map(jnp.asarray, part["runner"]["agent"]["actor_params"]), runner.agent.actor_params)
    wrong = {"runner": {"agent": {"actor_params": jax.tree.map(
        lambda s: jax.ShapeDtypeStruct((s.shape[0] + 1, *s.shape[1:]), s.dtype), shapes.agent.actor_params)}}}
    with pytest.raises(CheckpointError, match="written by another config"):
        ckpt.restore(wrong, partial=True)
    ckpt.close()


def test_a_step_that_is_not_there_is_named_not_called_damaged(setup, tmp_path):
    _, _, init, params, runner = setup
    ckpt = Checkpointer(tmp_path / "ck")
    ckpt.save(1, runner, {"chunk": 1})
    with pytest.raises(CheckpointError, match=r"ck/7 does not exist; the steps there are \[1\]$"):
        ckpt.restore(jax.eval_shape(init, jax.random.key(0), params), 7)
    ckpt.close()
    reader = Checkpointer(tmp_path / "none", create=False)  # a reader creates nothing
    assert reader.latest_step() is None and not (tmp_path / "none").exists()
    reader.close()
