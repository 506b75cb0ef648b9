"""`[asd] embedding_cache`: the visual encoder's results kept by input (gazed.perception.embedding_cache).

Exact: a run that reads them writes the same record as one that computes them; what is
stored is keyed by the model's identity as well as the input, and a damaged entry or a
disk that refuses a write costs a recomputation, not the run.
"""

from __future__ import annotations

import json
import logging
import stat

import numpy as np
import pytest

from gazed.config import load_config
from gazed.errors import ConfigError, GazedError
from gazed.perception.asd_model import AsdModel
from gazed.perception.embedding_cache import EmbeddingCache
from gazed.perception.scorer import SILENT_LOGIT
from helpers import MODELS, ROOT, SLOW_CPU, simulate, write_toml

SCENE = ROOT / "gazed" / "assets" / "demo_scene.mp4"


def _x(seed: int = 0, shape=(2, 5, 112, 112)) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


def test_a_result_is_found_by_its_input_and_the_model_s_identity(tmp_path):
    c = EmbeddingCache(tmp_path / "c", "graph-a|fp32|1")
    x, y = _x(), np.arange(12, dtype=np.float32).reshape(3, 4)
    assert c.get(c.key(x)) is None
    c.put(c.key(x), y)
    np.testing.assert_array_equal(c.get(c.key(x)), y)
    assert (c.hits, c.misses) == (1, 1)
    assert c.get(c.key(_x(1))) is None                          # other bytes
    assert c.get(c.key(x.reshape(5, 2, 112, 112))) is None      # the same bytes, another shape
    other_model = EmbeddingCache(tmp_path / "c", "graph-a|int8|1")
    assert other_model.get(other_model.key(x)) is None          # another model
    assert stat.S_IMODE((tmp_path / "c").stat().st_mode) == 0o700
    assert not list((tmp_path / "c").rglob("*.tmp"))             # written under a temporary name, renamed


def test_a_damaged_entry_is_computed_again_and_a_refused_write_only_logs(tmp_path, caplog):
    c = EmbeddingCache(tmp_path, "m")
    x = _x()
    c.put(c.key(x), np.ones(3, np.float32))
    entry = next(tmp_path.rglob("*.npy"))
    entry.write_bytes(b"\x93NUMPY junk")
    with caplog.at_level(logging.WARNING, logger="gazed"):
        assert c.get(c.key(x)) is None
    assert "unreadable" in caplog.text and "computing it again" in caplog.text
    c.put(c.key(x), np.full(3, 2.0, np.float32))
    np.testing.assert_array_equal(c.get(c.key(x)), np.full(3, 2.0, np.float32))
    # a place the entry cannot go (its sub-folder is a file): the run goes on
    other = _x(7)
    sub = tmp_path / c.key(other)[:2]
    if sub.exists():
        for p in sub.iterdir():
            p.unlink()
        sub.rmdir()
    sub.write_text("not a folder")
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="gazed"):
        c.put(c.key(other), np.ones(1, np.float32))
    assert "cannot write" in caplog.text and c.get(c.key(other)) is None


def test_a_folder_that_cannot_be_one_is_a_clear_error(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ConfigError, match="embedding_cache.*is a file"):
        load_config(write_toml(tmp_path / "c.toml", {"asd": {"embedding_cache": str(f)}}))
    with pytest.raises(GazedError, match=r"embedding_cache: cannot make the folder"):
        EmbeddingCache(f / "below", "m")


def test_the_model_reads_what_it_stored_bit_for_bit(tmp_path, ref):
    m = AsdModel.load(MODELS, "ava", threads=1, precision="fp32")
    faces = np.stack([ref["real50_visual"][:25], ref["rand50_visual"][:25]])
    plain = m.visual_embedding(faces)
    cache = m.use_cache(tmp_path)
    cold, warm = m.visual_embedding(faces), m.visual_embedding(faces)
    assert (cache.misses, cache.hits) == (1, 1)
    assert cold.tobytes() == plain.tobytes() == warm.tobytes()


def test_a_simulated_run_over_stored_results_writes_the_same_record(tmp_path):
    """The demo scene's first 4 s three times: without the cache, filling it, reading it."""
    folder = tmp_path / "embeddings"
    sections = {"camera": {"mount": "static"}}

    def run(name, cache):
        simulate(tmp_path, source=SCENE, duration=4.0, name=name,
                 sections={**sections, "asd": {"embedding_cache": cache}})
        return (tmp_path / f"{name}.jsonl").read_bytes()

    plain = run("plain", "")
    cold = run("cold", str(folder))
    stored = {p: p.stat().st_mtime_ns for p in folder.rglob("*.npy")}
    warm = run("warm", str(folder))
    assert plain == cold == warm
    scored = [r for r in map(json.loads, plain.splitlines()) if r["type"] == "faces" and r["faces"]]
    assert len(scored) >= 4 and all(f["score"] != SILENT_LOGIT for r in scored for f in r["faces"])
    assert len(stored) >= 4                                    # a batch per scored tick
    assert {p: p.stat().st_mtime_ns for p in folder.rglob("*.npy")} == stored   # read, not written again


def test_gazed_sim_says_how_often_the_store_was_read(tmp_path, capsys):
    """The hits and misses reach the run's summary (`gazed sim --json`): a first run fills the
    store, a second over the same pictures only reads it."""
    from gazed.cli import main as cli_main

    cfg = write_toml(tmp_path / "c.toml", {"camera": {"mount": "static"},
                                           "asd": {"threads": 1, "embedding_cache": str(tmp_path / "store")}})
    argv = ["--config", str(cfg), "sim", "--source", str(SCENE), "--duration", "4", "--cost", str(SLOW_CPU), "--json"]
    assert cli_main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert cli_main(argv) == 0
    second = json.loads(capsys.readouterr().out)
    assert first["embedding_cache_misses"] >= 2 and first["embedding_cache_hits"] == 0
    assert second["embedding_cache_hits"] == first["embedding_cache_misses"] and second["embedding_cache_misses"] == 0
