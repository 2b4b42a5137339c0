"""Training: a short run lowers the loss on a fixed batch; the loop writes checkpoints."""

import json

import numpy as np
import torch
from fsg.model import build_model
from fsg.train.trainer import TrainConfig, input_spec, make_example, map_losses, train

from .toydata import toy_samples


def test_make_example_shapes_and_normalisation():
    s = toy_samples(1)[0]
    x, y, hw = make_example(s, input_spec("fsg"), ("quality", "cos2", "sin2", "width", "height"),
                            np.random.default_rng(0), TrainConfig(), crop=96)
    assert x.shape == (4, 96, 96) and y.shape == (5, 96, 96) and hw == 1.0
    x, y, _ = make_example(s, input_spec("ggcnn2-depth"), ("quality",), None, TrainConfig())
    assert x.shape == (1, 300, 300) and abs(float(x.mean())) < 1e-4  # depth minus its mean
    assert y[0].max() == 1.0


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
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)

    def loss_now():
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
            return float(sum(map_losses(model(x), y, heads, hw).values()))

    model.train()
    first = loss_now()
    for _ in range(25):
        with torch.autocast("cpu", dtype=torch.bfloat16):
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
