"""Fine-tuning (fsg.train.finetune): a run started from a checkpoint's weights, with only some
heads trained, leaves every other parameter bit-identical, learns the named heads, resumes, and
refuses a source it cannot use with a message naming the field."""

import pytest
import torch
from fsg.train.config import TrainConfig
from fsg.train.finetune import parse_heads
from fsg.train.trainer import train

from .toydata import toy_samples

TOY = dict(model="fsg", batch_size=4, train_crop=48, threads=1, patience=10, val_fraction=0.2, bf16=False)


def _ck(path):
    return torch.load(str(path), map_location="cpu", weights_only=False)


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A 1-epoch FSG run: the checkpoint the fine-tunes start from."""
    out = tmp_path_factory.mktemp("src")
    train(toy_samples(5, seed=3), TrainConfig(epochs=1, **TOY), out, progress=False)
    return out / "last.pt"


def test_only_the_named_heads_change_and_the_source_is_recorded(source, tmp_path):
    samples = toy_samples(5, seed=3)
    cfg = TrainConfig(epochs=2, lr=1e-2, init_from=str(source), train_heads="height,height_logvar", **TOY)
    summary = train(samples, cfg, tmp_path / "ft", progress=False)
    before, after = _ck(source)["state_dict"], _ck(tmp_path / "ft" / "last.pt")["state_dict"]
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed == {"heads.height.weight", "heads.height.bias", "heads.height_logvar.weight",
                       "heads.height_logvar.bias"}
    init = summary["init_from"]
    assert init["path"] == str(source) and init["epoch"] == 1 and len(init["sha256"]) == 64
    assert summary["config"]["train_heads"] == "height,height_logvar"
    # Adam holds state for the four trained tensors only
    assert len(_ck(tmp_path / "ft" / "last.pt")["train_state"]["optimizer"]["state"]) == 4
    # the grasp maps' validation loss is the source's own, since the quality head is frozen
    src_val = _ck(source)["train_state"]["history"][-1]["val"]
    for h in summary["history"]:
        assert h["val"]["quality"] == pytest.approx(src_val["quality"], rel=1e-6)


def test_init_from_without_train_heads_starts_from_the_weights(source, tmp_path):
    """lr 0: nothing moves, so the run's weights are the source's, not a fresh initialisation."""
    train(toy_samples(5, seed=3), TrainConfig(epochs=1, lr=0.0, init_from=str(source), **TOY), tmp_path / "z",
          progress=False)
    a, b = _ck(source)["state_dict"], _ck(tmp_path / "z" / "last.pt")["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_a_fine_tune_resumes_to_the_uninterrupted_weights(source, tmp_path):
    samples = toy_samples(5, seed=3)
    kw = dict(lr=1e-2, init_from=str(source), train_heads="height", **TOY)
    train(samples, TrainConfig(epochs=3, **kw), tmp_path / "full", progress=False)
    train(samples, TrainConfig(epochs=3, max_minutes=0.0, **kw), tmp_path / "cut", progress=False)
    train(samples, TrainConfig(epochs=3, **kw), tmp_path / "cut", progress=False, resume=True)
    a, b = _ck(tmp_path / "full" / "last.pt")["state_dict"], _ck(tmp_path / "cut" / "last.pt")["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_bad_sources_and_heads_are_refused_with_the_field(source, tmp_path):
    samples = toy_samples(3, seed=1)
    with pytest.raises(ValueError, match="init_from: no checkpoint file"):
        train(samples, TrainConfig(epochs=1, init_from=str(tmp_path / "missing.pt"), **TOY), tmp_path / "a")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="init_from: .* is not a training checkpoint"):
        train(samples, TrainConfig(epochs=1, init_from=str(junk), **TOY), tmp_path / "b")
    with pytest.raises(ValueError, match="holds a 'fsg' model, not 'ggcnn2-rgbd'"):
        train(samples, TrainConfig(epochs=1, init_from=str(source), **{**TOY, "model": "ggcnn2-rgbd"}), tmp_path / "c")
    with pytest.raises(ValueError, match="rgb_norm: checkpoint 'mean', given 'standardise'"):
        train(samples, TrainConfig(epochs=1, init_from=str(source), rgb_norm="standardise", **TOY), tmp_path / "d")
    with pytest.raises(ValueError, match="does not fit this network"):  # the source has DO-Conv layers
        train(samples, TrainConfig(epochs=1, init_from=str(source), doconv=False, **TOY), tmp_path / "e")
    with pytest.raises(ValueError, match="train_heads: heigth not among the model's heads"):
        train(samples, TrainConfig(epochs=1, train_heads="quality,heigth", **TOY), tmp_path / "f")
    assert parse_heads(None, ("quality",)) is None and parse_heads("", ("quality",)) is None
    assert parse_heads(" height , height_logvar", ("height", "height_logvar")) == ("height", "height_logvar")
