"""Training: a short run lowers the loss on a fixed batch; the loop writes checkpoints; the height
log-variance's NLL; resumed runs give the weights of an uninterrupted one; why a run stopped."""

import json
import math

import numpy as np
import pytest
import torch
from fsg.model import build_model
from fsg.model.export import load_checkpoint
from fsg.train.config import TrainConfig, resolve_bf16
from fsg.train.trainer import input_spec, make_example, map_losses, train

from .toydata import toy_samples


def test_make_example_shapes_and_normalisation():
    s = toy_samples(1)[0]
    x, y, hw = make_example(s, input_spec("fsg"), ("quality", "cos2", "sin2", "width", "height"),
                            np.random.default_rng(0), TrainConfig(), crop=96)
    assert x.shape == (4, 96, 96) and y.shape == (5, 96, 96) and hw == 1.0
    x, y, _ = make_example(s, input_spec("ggcnn2-depth"), ("quality",), None, TrainConfig())
    assert x.shape == (1, 300, 300) and abs(float(x.mean())) < 1e-4  # depth minus its mean
    assert y[0].max() == 1.0


def test_make_example_erases_the_glass_with_its_probability():
    s = toy_samples(1)[0]  # an opaque box 20-100 mm tall: call it glass for the test
    s.glass_mask = np.asarray(s.depth < 0.999)
    spec, heads = input_spec("ggcnn2-depth"), ("quality",)
    no_aug = dict(photometric=False, glass_erase_p=0.0)
    x0, _, _ = make_example(s, spec, heads, np.random.default_rng(0), TrainConfig(**no_aug))
    x1, _, _ = make_example(s, spec, heads, np.random.default_rng(0), TrainConfig(**{**no_aug, "glass_erase_p": 1.0}))
    assert np.ptp(x0) > 0.015 and np.ptp(x1) < 0.002  # the box stands out; erased, the table is flat
    s.glass_mask = None  # a sample without a mask is never erased, the random stream unchanged
    x2, _, _ = make_example(s, spec, heads, np.random.default_rng(0), TrainConfig(**{**no_aug, "glass_erase_p": 1.0}))
    assert np.array_equal(x0, x2)
    with pytest.raises(ValueError, match="glass_erase_p"):
        train(toy_samples(2), TrainConfig(glass_erase_p=1.5), "unused")
    s.glass_mask = np.asarray(s.depth < 0.999)  # an erased sample's height loss: learnt, or skipped
    hspec, hheads = input_spec("fsg"), ("quality", "cos2", "sin2", "width", "height")
    erase = {**no_aug, "glass_erase_p": 1.0}
    _, _, hw_learn = make_example(s, hspec, hheads, np.random.default_rng(0), TrainConfig(**erase))
    _, _, hw_skip = make_example(s, hspec, hheads, np.random.default_rng(0),
                                 TrainConfig(**erase, glass_erase_height="skip"))
    _, _, hw_kept = make_example(s, hspec, hheads, np.random.default_rng(0),
                                 TrainConfig(**no_aug, glass_erase_height="skip"))  # not erased: learnt
    assert (hw_learn, hw_skip, hw_kept) == (1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="glass_erase_height"):
        train(toy_samples(2), TrainConfig(glass_erase_height="sometimes"), "unused")


def test_make_example_drops_the_colour_image_with_its_probability():
    s = toy_samples(1)[0]  # a red box on a grey table
    spec, heads = input_spec("fsg"), ("quality",)
    cfg = dict(photometric=False)
    x0, y0, _ = make_example(s, spec, heads, np.random.default_rng(0), TrainConfig(**cfg))
    x1, y1, _ = make_example(s, spec, heads, np.random.default_rng(0), TrainConfig(**cfg, rgb_drop_p=1.0))
    rgb0, rgb1 = x0[1:], x1[1:]  # channels: depth, r, g, b
    assert np.ptp(rgb0) > 0.3 and np.ptp(rgb1) < 0.01  # the box stands out; dropped, one flat colour
    assert np.array_equal(x0[0], x1[0]) and np.array_equal(y0, y1)  # depth and labels untouched
    xd, _, _ = make_example(s, input_spec("ggcnn2-depth"), heads, np.random.default_rng(0),
                            TrainConfig(**cfg, rgb_drop_p=1.0))  # a depth model has no colour to drop
    assert xd.shape[0] == 1
    with pytest.raises(ValueError, match="rgb_drop_p"):
        train(toy_samples(2), TrainConfig(rgb_drop_p=-0.1), "unused")


def test_short_training_lowers_loss_on_fixed_batch():
    torch.manual_seed(0)
    samples = toy_samples(4, seed=1)
    cfg = TrainConfig(model="fsg", augment=False)
    heads = ("quality", "cos2", "sin2", "width", "height")
    ex = [make_example(s, input_spec("fsg"), heads, None, cfg, crop=None) for s in samples]
    # a fixed 96x96 window around each grasp keeps the test fast
    xs, ys = [], []
    for s, (x, y, _) in zip(samples, ex):
        cx, cy = (int(round(c)) for c in s.rects[0].center)
        x0, y0 = min(max(cx - 48, 0), 204), min(max(cy - 48, 0), 204)
        xs.append(x[:, y0:y0 + 96, x0:x0 + 96])
        ys.append(y[:, y0:y0 + 96, x0:x0 + 96])
    x, y = torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys))
    hw = torch.ones(len(x))
    model = build_model("fsg")
    heads = model.output_names  # + height_logvar, learnt without a label map
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)

    bf16 = resolve_bf16(None)  # bf16 where this CPU computes it natively (as training does), else fp32

    def loss_now():
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            return float(sum(map_losses(model(x), y, heads, hw).values()))

    model.train()
    first = loss_now()
    for _ in range(25):
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            ls = map_losses(model(x), y, heads, hw)
        opt.zero_grad()
        sum(ls.values()).backward()
        opt.step()
    assert loss_now() < 0.5 * first


def test_train_loop_checkpoints_and_history(tmp_path):
    samples = toy_samples(6, seed=2)
    cfg = TrainConfig(model="ggcnn2-depth", epochs=2, batch_size=4, train_crop=64, threads=1, patience=5)
    summary = train(samples, cfg, tmp_path, progress=False)
    assert summary["epochs"] == 2 and summary["n_val"] == 1 and summary["n_train"] == 5
    assert (tmp_path / "best.pt").exists() and (tmp_path / "last.pt").exists()
    hist = json.loads((tmp_path / "history.json").read_text())
    assert len(hist) == 2 and all(np.isfinite(h["val"]["total"]) for h in hist)
    # same seed, same result (deterministic)
    s2 = train(samples, cfg, tmp_path / "again", progress=False)
    assert s2["history"][-1]["val"]["total"] == summary["history"][-1]["val"]["total"]


HEADS6 = ("quality", "cos2", "sin2", "width", "height", "height_logvar")


def test_height_nll_on_the_detached_residual_with_the_height_weights():
    torch.manual_seed(0)
    target = torch.rand(3, 5, 8, 8)
    outs = [torch.rand(3, 1, 8, 8, requires_grad=True) for _ in range(5)]
    logvar = torch.full((3, 1, 8, 8), -3.0, requires_grad=True)
    hw = torch.tensor([1.0, 0.0, 1.0])  # the middle sample has no height labels
    with_lv = map_losses([*outs, logvar], target, HEADS6, hw)
    without = map_losses(outs, target, HEADS6[:5], hw)
    assert set(with_lv) == set(without) | {"height_nll"}
    assert all(torch.equal(with_lv[k], without[k]) for k in without)  # the MSE terms are today's
    r2 = (outs[4].detach() - target[:, 4:5]) ** 2
    per = (0.5 * (-3.0 + r2 * math.exp(3.0))).mean(dim=(1, 2, 3))
    assert float(with_lv["height_nll"].detach()) == pytest.approx(float((per[0] + per[2]) / 2), rel=1e-6)
    with_lv["height_nll"].backward()
    assert outs[4].grad is None  # the NLL does not move the mean height
    assert logvar.grad[1].abs().max() == 0 and logvar.grad[0].abs().max() > 0  # unlabelled sample: no gradient
    # its minimum is at logvar = log r^2: the NLL teaches the spread of the residual
    best = torch.log(r2.mean(dim=(1, 2, 3), keepdim=True)).expand_as(logvar)
    assert float(map_losses([*outs, best], target, HEADS6, hw)["height_nll"]) < float(with_lv["height_nll"])


def test_height_loss_over_the_grasp_pixels_only():
    torch.manual_seed(1)
    target = torch.zeros(2, 5, 8, 8)
    target[0, 0, 2:4, 2:5] = 1.0  # sample 0: six grasp pixels (quality label > 0) of height 0.5
    target[0, 4, 2:4, 2:5] = 0.5  # sample 1: no grasp pixel at all
    outs = [torch.rand(2, 1, 8, 8, requires_grad=True) for _ in range(5)]
    logvar = torch.full((2, 1, 8, 8), -2.0, requires_grad=True)
    hw = torch.tensor([1.0, 1.0])
    ls = map_losses([*outs, logvar], target, HEADS6, hw, "grasps")
    r2 = (outs[4].detach()[0, 0, 2:4, 2:5] - 0.5) ** 2
    assert float(ls["height"]) == pytest.approx(float(r2.mean()), rel=1e-6)  # sample 1 weighs 0
    assert float(ls["height_nll"]) == pytest.approx(float((0.5 * (-2.0 + r2 * math.exp(2.0))).mean()), rel=1e-6)
    whole = map_losses([*outs, logvar], target, HEADS6, hw)
    assert all(torch.equal(ls[k], whole[k]) for k in ("quality", "cos2", "sin2", "width"))  # only the height's changes
    ls["height"].backward()
    g = outs[4].grad
    assert g[0, 0, 2:4, 2:5].abs().min() > 0 and g[0, 0, 5:].abs().max() == 0 and g[1].abs().max() == 0
    with pytest.raises(ValueError, match="height_region"):
        map_losses(outs, target, HEADS6[:5], hw, "everywhere")


TOY = dict(model="fsg", batch_size=4, train_crop=48, threads=1, patience=10, val_fraction=0.2)


def _weights(path):
    return torch.load(str(path), map_location="cpu", weights_only=False)["state_dict"]


def test_resumed_run_equals_the_uninterrupted_one(tmp_path):
    """2 + 2 epochs (cut, then --resume) give bitwise the weights, Adam state and losses of 4 epochs."""
    samples = toy_samples(5, seed=3)
    full = train(samples, TrainConfig(epochs=4, **TOY), tmp_path / "full", progress=False)
    cut = train(samples, TrainConfig(epochs=2, **TOY), tmp_path / "cut", progress=False)
    assert cut["stop_reason"] == "epoch_limit" and cut["epochs"] == 2
    resumed = train(samples, TrainConfig(epochs=4, **TOY), tmp_path / "cut", progress=False, resume=True)
    assert resumed["resumed_from_epoch"] == 2 and resumed["epochs"] == 4 and resumed["stop_reason"] == "epoch_limit"
    for name in ("last.pt", "best.pt"):
        a, b = _weights(tmp_path / "full" / name), _weights(tmp_path / "cut" / name)
        assert all(torch.equal(a[k], b[k]) for k in a), name
    ka = torch.load(str(tmp_path / "full" / "last.pt"), weights_only=False)["train_state"]["optimizer"]["state"]
    kb = torch.load(str(tmp_path / "cut" / "last.pt"), weights_only=False)["train_state"]["optimizer"]["state"]
    assert all(torch.equal(ka[i]["exp_avg_sq"], kb[i]["exp_avg_sq"]) for i in ka)
    losses = [(h["train"], h["val"]) for h in full["history"]]
    assert [(h["train"], h["val"]) for h in resumed["history"]] == losses
    assert [h["session"] for h in resumed["history"]] == [0, 0, 1, 1]
    assert all("height_nll" in h["train"] and math.isfinite(h["val"]["height_nll"]) for h in full["history"])
    # the selection loss is the MSE sum, the NLL logged beside it
    v = full["history"][-1]["val"]
    assert v["total"] == pytest.approx(sum(x for k, x in v.items() if k not in ("total", "height_nll")))
    hist = json.loads((tmp_path / "cut" / "history.json").read_text())
    assert [h.get("stopped") for h in hist] == [None, "epoch_limit", None, "epoch_limit"]
    # resuming a run that reached its epochs runs nothing
    again = train(samples, TrainConfig(epochs=4, **TOY), tmp_path / "cut", progress=False, resume=True)
    assert again["epochs"] == 4 and again["stop_reason"] == "epoch_limit"


def test_bf16_autocast_auto_follows_the_cpu_and_a_resumed_run(tmp_path, monkeypatch):
    """auto = bf16 only where the CPU computes it natively; a resumed run keeps its recorded choice."""
    assert resolve_bf16(None, flags=frozenset({"avx512f", "amx_tile", "amx_bf16"})) is True
    assert resolve_bf16(None, flags=frozenset({"avx2", "avx512f"})) is False  # emulated there: fp32
    assert resolve_bf16(False, recorded=True, flags=frozenset({"amx_bf16"})) is False  # a given choice wins
    assert resolve_bf16(None, recorded=True, flags=frozenset({"avx2"})) is True
    samples = toy_samples(4, seed=6)
    toy = {**TOY, "model": "ggcnn2-depth"}
    first = train(samples, TrainConfig(epochs=1, bf16=False, **toy), tmp_path / "run", progress=False)
    assert first["config"]["bf16"] is False
    # on a CPU with native bf16, auto alone would pick bf16 and the resume would refuse the change
    monkeypatch.setattr("fsg.ort_session.cpu_flags", lambda *a: frozenset({"amx_bf16"}))
    more = train(samples, TrainConfig(epochs=2, **toy), tmp_path / "run", progress=False, resume=True)
    assert more["config"]["bf16"] is False and more["epochs"] == 2
    fresh = train(samples, TrainConfig(epochs=1, lr=0.0, **toy), tmp_path / "fresh", progress=False)
    assert fresh["config"]["bf16"] is True  # recorded resolved, never None
    monkeypatch.setattr("fsg.ort_session.cpu_flags", lambda *a: frozenset({"avx2"}))
    with pytest.raises(ValueError, match="bf16"):  # an explicit other choice is still refused on resume
        train(samples, TrainConfig(epochs=2, bf16=False, **toy), tmp_path / "fresh", progress=False, resume=True)


def test_time_cap_early_stopping_and_resume_checks(tmp_path):
    samples = toy_samples(5, seed=4)
    toy = {**TOY, "model": "ggcnn2-depth"}
    capped = train(samples, TrainConfig(epochs=5, max_minutes=0.0, **toy), tmp_path / "cap", progress=False)
    assert capped["stop_reason"] == "time_cap" and capped["epochs"] == 1
    st = torch.load(str(tmp_path / "cap" / "last.pt"), weights_only=False)["train_state"]
    assert st["epoch"] == 1 and st["stop_reason"] == "time_cap"
    more = train(samples, TrainConfig(epochs=2, **toy), tmp_path / "cap", progress=False, resume=True)
    assert more["epochs"] == 2 and more["stop_reason"] == "epoch_limit"
    with pytest.raises(ValueError, match="lr: checkpoint 0.003, given 0.001"):
        train(samples, TrainConfig(epochs=3, lr=1e-3, **toy), tmp_path / "cap", progress=False, resume=True)
    with pytest.raises(ValueError, match="other samples"):
        train(toy_samples(5, seed=5), TrainConfig(epochs=3, **toy), tmp_path / "cap", progress=False, resume=True)
    with pytest.raises(FileNotFoundError, match="last.pt"):
        train(samples, TrainConfig(**toy), tmp_path / "none", progress=False, resume=True)
    # a cosine schedule spans the epochs: cut by the time cap, resumed with the same epochs, it equals
    # the uninterrupted run; other epochs are refused
    cos = {**toy, "lr_schedule": "cosine"}
    whole = train(samples, TrainConfig(epochs=3, **cos), tmp_path / "cos", progress=False)
    train(samples, TrainConfig(epochs=3, max_minutes=0.0, **cos), tmp_path / "cos-cut", progress=False)
    with pytest.raises(ValueError, match="cut such a run with --max-minutes"):
        train(samples, TrainConfig(epochs=4, **cos), tmp_path / "cos-cut", progress=False, resume=True)
    rest = train(samples, TrainConfig(epochs=3, **cos), tmp_path / "cos-cut", progress=False, resume=True)
    assert [h["val"] for h in rest["history"]] == [h["val"] for h in whole["history"]]
    a, b = _weights(tmp_path / "cos" / "last.pt"), _weights(tmp_path / "cos-cut" / "last.pt")
    assert all(torch.equal(a[k], b[k]) for k in a)
    # lr 0: the validation loss never improves after epoch 1, patience 1 stops after epoch 2
    early = train(samples, TrainConfig(epochs=5, lr=0.0, **{**toy, "patience": 1}), tmp_path / "es", progress=False)
    assert early["stop_reason"] == "early_stopping" and early["epochs"] == 2 and early["best_epoch"] == 1
    done = train(samples, TrainConfig(epochs=9, lr=0.0, **{**toy, "patience": 1}), tmp_path / "es",
                 progress=False, resume=True)
    assert done["epochs"] == 2 and done["stop_reason"] == "early_stopping"  # an early-stopped run stays stopped
    assert load_checkpoint(tmp_path / "es" / "best.pt").spec.name == "ggcnn2-depth"


def test_training_layout_is_channels_last_and_changes_only_rounding(tmp_path, monkeypatch):
    """Training runs the network and its batches in NHWC (TRAIN_MEMORY_FORMAT, for speed): the same
    gradients as NCHW but for float rounding, the same losses over a short run, and best.pt
    reloads as a plain (NCHW) model whose outputs match the trained one's."""
    from fsg.train import trainer

    samples = toy_samples(6, seed=4)
    cfg = TrainConfig(model="fsg", epochs=2, batch_size=3, train_crop=64, threads=1, patience=5, bf16=False,
                      doconv=False)  # the shipped recipe's plain convolutions
    heads = build_model("fsg").output_names
    x, y, hw = next(trainer.batches(samples, np.arange(3), cfg, input_spec("fsg"), heads, None, None))
    assert x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous()

    def grads(fmt):
        torch.manual_seed(0)
        m = build_model("fsg", doconv=False).to(memory_format=fmt)
        sum(map_losses(m(x.contiguous(memory_format=fmt)), y, heads, hw).values()).backward()
        return {k: p.grad for k, p in m.named_parameters()}

    g_nhwc, g_nchw = grads(torch.channels_last), grads(torch.contiguous_format)
    for k in g_nchw:  # other summation orders (and a ReLU at 0 may flip): relative to the norm
        assert float((g_nhwc[k] - g_nchw[k]).norm() / g_nchw[k].norm()) < 1e-2, k

    fast = train(samples, cfg, tmp_path / "nhwc", progress=False)
    monkeypatch.setattr(trainer, "TRAIN_MEMORY_FORMAT", torch.contiguous_format)
    plain = train(samples, cfg, tmp_path / "nchw", progress=False)
    for a, b in zip(fast["history"], plain["history"]):
        assert a["val"]["total"] == pytest.approx(b["val"]["total"], rel=1e-3)
    state = torch.load(tmp_path / "nhwc" / "last.pt", weights_only=False)["state_dict"]
    assert any(v.dim() == 4 and v.is_contiguous(memory_format=torch.channels_last) and not v.is_contiguous()
               for v in state.values())
    model = load_checkpoint(tmp_path / "nhwc" / "last.pt")
    assert all(p.is_contiguous() for p in model.parameters())
    trained = build_model("fsg", doconv=False).to(memory_format=torch.channels_last)
    trained.load_state_dict(state)
    with torch.no_grad():
        want, got = trained.eval()(x), model(x.contiguous())
    for g, w in zip(got, want, strict=True):  # one map per head
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-5)


def test_a_run_with_wider_filters_exports_them_and_resumes_only_with_them(tmp_path):
    samples = toy_samples(5, seed=4)
    wide = dict(TOY, doconv=False, filters=(8, 16, 16, 24))
    train(samples, TrainConfig(epochs=1, **wide), tmp_path, progress=False)
    m = load_checkpoint(tmp_path / "best.pt")  # the checkpoint rebuilds the run's own trunk
    assert m.spec.filters == (8, 16, 16, 24) and m.heads["quality"].in_channels == 24
    with pytest.raises(ValueError, match="filters"):
        train(samples, TrainConfig(epochs=2, **dict(wide, filters=None)), tmp_path, progress=False, resume=True)
    again = train(samples, TrainConfig(epochs=2, **wide), tmp_path, progress=False, resume=True)
    assert again["epochs"] == 2 and list(again["config"]["filters"]) == [8, 16, 16, 24]


def test_train_cli_refuses_bad_filters_before_loading_data(tmp_path, capsys):
    from fsg.cli import main

    rc = main(["train", "--model", "fsg", "--data", str(tmp_path / "absent"), "--out", str(tmp_path / "o"),
               "--filters", "16,32,x,16"])
    assert rc == 2 and "--filters" in capsys.readouterr().err
