"""Networks: shapes, heads, DO-Conv folding exactness, ONNX export parity."""

import numpy as np
import pytest
import torch
from fsg.model import MODEL_NAMES, DOConv2d, architecture_summary, build_model, fold_doconv, has_doconv
from fsg.model.export import check_parity, export_onnx, export_random_model, onnx_session, parity


@pytest.mark.parametrize("name,cin,heads", [("fsg", 4, 5), ("ggcnn2-rgbd", 4, 4), ("ggcnn2-depth", 1, 4)])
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
    assert 6.5 < a["gflop_300x300"] < 7.1  # DESIGN.md: about 6.8 GFLOP
    assert architecture_summary("ggcnn2-rgbd")["filters"] == [16, 16, 32, 16]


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
    assert names == ["quality", "cos2", "sin2", "width", "height"]
    out = dict(zip(names, sess.run(None, {"input": np.zeros((1, 4, 300, 300), np.float32)})))
    assert 0 <= out["width"].min() and out["width"].max() <= 1


def test_parity_reports_every_map(tmp_path):
    m = build_model("ggcnn2-depth")
    p = export_onnx(m, tmp_path / "d.onnx")
    d = parity(m, p, np.zeros((1, 1, 300, 300), np.float32))
    assert list(d) == ["quality", "cos2", "sin2", "width"]
