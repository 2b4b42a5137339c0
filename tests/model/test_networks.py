"""Networks: shapes, heads, DO-Conv folding exactness, ONNX export parity."""

import math

import numpy as np
import pytest
import torch
from fsg.model import (
    LOGVAR_MAX,
    LOGVAR_MIN,
    MODEL_NAMES,
    DOConv2d,
    architecture_summary,
    build_model,
    fold_doconv,
    has_doconv,
)
from fsg.model.export import check_parity, export_onnx, export_random_model, onnx_session, parity


@pytest.mark.parametrize("name,cin,heads", [("fsg", 4, 6), ("ggcnn2-rgbd", 4, 4), ("ggcnn2-depth", 1, 4)])
def test_shapes_and_heads(name, cin, heads):
    m = build_model(name).eval()
    with torch.no_grad():
        out = m(torch.randn(2, cin, 300, 300))
    assert len(out) == heads and all(o.shape == (2, 1, 300, 300) for o in out)
    assert has_doconv(m) == (name == "fsg")


def test_unknown_model_name_is_clear():
    with pytest.raises(ValueError, match="model name"):
        build_model("resnet")


def test_architecture_numbers():
    a = architecture_summary("fsg")
    assert a["filters"] == [16, 32, 64, 16]
    assert 6.5 < a["gflop_300x300"] < 7.1  # docs/model.md: 6.85 GFLOP
    assert architecture_summary("ggcnn2-rgbd")["filters"] == [16, 16, 32, 16]


def test_filters_override_widens_the_trunk_and_its_card():
    m = build_model("fsg", doconv=False, filters=(16, 32, 64, 32)).eval()
    assert m.spec.filters == (16, 32, 64, 32) and m.heads["quality"].in_channels == 32
    with torch.no_grad():
        assert all(o.shape == (1, 1, 300, 300) for o in m(torch.randn(1, 4, 300, 300)))
    a, base = architecture_summary("fsg", False, (16, 32, 64, 32)), architecture_summary("fsg", False)
    assert a["filters"] == [16, 32, 64, 32] and a["params"] > base["params"]
    assert a["gflop_300x300"] > base["gflop_300x300"] and "filters 16/32/64/32 (not the spec's)" in a["description"]
    assert "not the spec" not in base["description"]
    for bad in ((16, 32, 64), (0, 32, 64, 16), (16, 32, 64, 1000)):
        with pytest.raises(ValueError, match="filters"):
            build_model("fsg", filters=bad)


def test_doconv_equals_plain_conv_with_composed_kernel_and_folds_exactly():
    torch.manual_seed(0)
    layer = DOConv2d(3, 5, 5, padding=4, dilation=2)
    with torch.no_grad():
        layer.D.normal_(0, 0.3)  # non-identity depthwise part
    x = torch.randn(2, 3, 21, 17)
    ref = torch.nn.functional.conv2d(x.double(), layer.composed_weight(torch.float64), layer.bias.double(),
                                     padding=4, dilation=2)
    assert torch.allclose(layer(x).double(), ref, atol=1e-5)
    conv = layer.to_conv2d()
    assert isinstance(conv, torch.nn.Conv2d)
    assert torch.allclose(conv(x), layer(x), atol=1e-5)


def test_fold_whole_fsg_model_exact():
    torch.manual_seed(1)
    m = build_model("fsg").eval()
    with torch.no_grad():
        for mod in m.modules():
            if isinstance(mod, DOConv2d) and mod.D is not None:
                mod.D.normal_(0, 0.05)
    x = torch.randn(1, 4, 300, 300)
    with torch.no_grad():
        before = m(x)
        fold_doconv(m)
        after = m(x)
    assert not has_doconv(m)
    for a, b in zip(before, after):
        assert torch.max(torch.abs(a - b)).item() < 1e-5


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_export_parity_random_and_real_inputs(tmp_path, name):
    torch.manual_seed(2)
    m = build_model(name)
    path = export_onnx(m, tmp_path / f"{name}.onnx")
    cin = m.spec.in_channels
    rnd = np.random.default_rng(0).standard_normal((2, cin, 300, 300)).astype(np.float32)
    # a "real-looking" input: table depth offset with an object blob, RGB mean-subtracted
    real = np.zeros((1, cin, 300, 300), np.float32)
    yy, xx = np.mgrid[:300, :300]
    blob = ((xx - 150) ** 2 + (yy - 140) ** 2) < 40 ** 2
    real[0, 0] = np.where(blob, -0.05, 0.01)
    if cin == 4:
        real[0, 1:] = np.where(blob, 0.3, -0.1)
    diffs = check_parity(m, path, rnd)
    assert set(diffs) == set(m.output_names)
    check_parity(m, path, real)
    sess = onnx_session(path)
    assert sess.get_inputs()[0].name == "input"
    assert [o.name for o in sess.get_outputs()] == list(m.output_names)
    out = sess.run(None, {"input": np.concatenate([rnd, rnd[:1]])})  # dynamic batch of 3
    assert all(o.shape == (3, 1, 300, 300) for o in out)


def test_export_random_model_interface(tmp_path):
    p = export_random_model("fsg", tmp_path / "r.onnx", seed=3)
    sess = onnx_session(p)
    names = [o.name for o in sess.get_outputs()]
    assert names == ["quality", "cos2", "sin2", "width", "height", "height_logvar"]
    out = dict(zip(names, sess.run(None, {"input": np.zeros((1, 4, 300, 300), np.float32)})))
    assert 0 <= out["width"].min() and out["width"].max() <= 1


def test_height_logvar_clamped_in_eval_linear_in_training():
    m = build_model("fsg")
    with torch.no_grad():
        m.heads["height_logvar"].bias.fill_(-40.0)  # far below the eval range
        x = torch.randn(1, 4, 64, 64)
        lv_train = m.train()(x)[-1]
        lv_eval = m.eval()(x)[-1]
    assert lv_train.max() < LOGVAR_MIN and torch.all(lv_eval == LOGVAR_MIN)
    with torch.no_grad():
        m.heads["height_logvar"].bias.fill_(40.0)
        assert torch.all(m.eval()(x)[-1] == LOGVAR_MAX)


def test_exported_sigma_decodes_through_onnxruntime(tmp_path):
    """The card's output section, a real exported FSG model in onnxruntime, the service's decoder."""
    from fsg.postprocess import decode_outputs, detect_grasps
    from fsg.train.cards import base_card

    torch.manual_seed(4)
    m = build_model("fsg")
    with torch.no_grad():
        m.heads["height_logvar"].bias.fill_(-6.0)  # sigma about 0.2 m * exp(-3) = 10 mm
    path = export_onnx(m, tmp_path / "fsg.onnx")
    card = base_card("fsg")
    assert card["output"]["height_sigma"] == "logvar_normalised" and "height_logvar" in card["output"]["maps"]
    assert base_card("ggcnn2-rgbd")["output"]["height_sigma"] is None
    x = np.random.default_rng(1).standard_normal((1, 4, 300, 300)).astype(np.float32)
    assert check_parity(m, path, x)["height_logvar"] < 1e-4
    sess = onnx_session(path)
    out = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {"input": x})))
    maps = decode_outputs(out, card["output"])
    np.testing.assert_allclose(maps.height_sigma_m, np.exp(0.5 * out["height_logvar"][0, 0]) * 0.2, rtol=1e-6)
    g = detect_grasps(maps, top_k=1)[0]
    x0, y0 = int(g.grasp.x), int(g.grasp.y)
    win = maps.height_sigma_m[max(0, y0 - 2):y0 + 3, max(0, x0 - 2):x0 + 3]  # the 5 x 5 window, as for h*
    assert g.h_sigma == pytest.approx(float(np.median(win)))
    assert 0.001 < g.h_sigma < 0.05
    # a card that declares no sigma output ignores the map; an unknown encoding is refused
    assert decode_outputs(out, {**card["output"], "height_sigma": None}).height_sigma_m is None
    no_head = decode_outputs({k: v for k, v in out.items() if k != "height_logvar"})
    assert no_head.height_sigma_m is None and math.isnan(detect_grasps(no_head, top_k=1)[0].h_sigma)
    with pytest.raises(ValueError, match="height_sigma"):
        decode_outputs(out, {**card["output"], "height_sigma": "std_metres"})


def test_parity_reports_every_map(tmp_path):
    m = build_model("ggcnn2-depth")
    p = export_onnx(m, tmp_path / "d.onnx")
    d = parity(m, p, np.zeros((1, 1, 300, 300), np.float32))
    assert list(d) == ["quality", "cos2", "sin2", "width"]


def test_height_logvar_gradient_stays_in_its_head():
    """The log-variance's NLL trains its 1x1 head only: no gradient reaches the shared trunk or the
    other heads (an NLL through the trunk drowned the grasp maps' MSE in training)."""
    import torch
    from fsg.model.networks import build_model

    torch.manual_seed(0)
    m = build_model("fsg").train()
    outs = dict(zip(m.output_names, m(torch.randn(1, 4, 64, 64))))
    outs["height_logvar"].sum().backward()
    assert m.heads["height_logvar"].weight.grad.abs().sum() > 0
    for name, p in m.named_parameters():
        if not name.startswith("heads.height_logvar"):
            assert p.grad is None or float(p.grad.abs().sum()) == 0.0, name


def test_fsg_with_plain_convolutions_for_the_doconv_ab(tmp_path):
    """build_model(doconv=False): FSG's filters and heads without DO-Conv; its checkpoint reloads as such."""
    import torch
    from fsg.model.doconv import has_doconv
    from fsg.model.export import load_checkpoint
    from fsg.model.networks import build_model

    plain, do = build_model("fsg", doconv=False), build_model("fsg")
    assert not has_doconv(plain) and has_doconv(do)
    assert plain.output_names == do.output_names
    torch.save({"model_name": "fsg", "state_dict": plain.state_dict(), "config": {"doconv": False}}, tmp_path / "c.pt")
    back = load_checkpoint(tmp_path / "c.pt")
    assert not has_doconv(back)


def test_architecture_summary_follows_the_runs_doconv_choice():
    plain = architecture_summary("fsg", doconv=False)
    assert plain["doconv_in_training"] is False and plain["params_training"] == plain["params"]
    do = architecture_summary("fsg")
    assert do["doconv_in_training"] is True and do["params_training"] > do["params"] == plain["params"]
