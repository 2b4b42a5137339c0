"""ONNX export of the grasp networks.

The exported graph (the inference contract of the service):
  input  "input"  (N, C, 300, 300) float32, N dynamic; C = 4 [depth, r, g, b] or 1 [depth];
  outputs "quality", "cos2", "sin2", "width" (+ "height", "height_logvar" for fsg), each
  (N, 1, 300, 300) float32; height_logvar = log-variance of height / HEIGHT_SCALE_M.
DO-Conv layers are folded into plain convolutions before export (there are no batch-norm
statistics in these networks); the model is exported in eval mode (width/height clamped to [0, 1],
height_logvar to [LOGVAR_MIN, LOGVAR_MAX] = [-14, 2]). The parity check covers every output.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np
import torch

from .doconv import fold_doconv
from .networks import INPUT_SIZE, GGCNN2Net, build_model

log = logging.getLogger(__name__)
PARITY_TOLERANCE = 1e-4


def export_onnx(model: GGCNN2Net, path: str | Path, opset: int = 17) -> Path:
    """Fold DO-Conv, export `model` to ONNX at `path` (fixed 300x300, dynamic batch), check it."""
    import onnx

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = fold_doconv(model).float().eval()
    dummy = torch.zeros(1, model.spec.in_channels, INPUT_SIZE, INPUT_SIZE)
    names = list(model.output_names)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model, (dummy,), str(path), input_names=["input"], output_names=names,
            dynamic_axes={"input": {0: "N"}, **{n: {0: "N"} for n in names}},
            opset_version=opset, do_constant_folding=True, dynamo=False,
        )
    proto = onnx.load(str(path))
    onnx.checker.check_model(proto, full_check=True)
    return path


def onnx_session(path: str | Path, threads: int = 1):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), sess_options=so, providers=["CPUExecutionProvider"])


def parity(model: GGCNN2Net, path: str | Path, inputs: np.ndarray) -> dict[str, float]:
    """Max |onnxruntime - torch| per output map on `inputs` (N, C, 300, 300) float32."""
    model = fold_doconv(model).float().eval()
    sess = onnx_session(path)
    x = np.ascontiguousarray(inputs, dtype=np.float32)
    ort_out = sess.run(None, {"input": x})
    with torch.no_grad():
        t_out = model(torch.from_numpy(x))
    return {n: float(np.max(np.abs(o - t.numpy())))
            for n, o, t in zip(model.output_names, ort_out, t_out, strict=True)}


def check_parity(model: GGCNN2Net, path: str | Path, inputs: np.ndarray,
                 tol: float = PARITY_TOLERANCE) -> dict[str, float]:
    """Raise AssertionError naming the map when onnxruntime and torch differ by >= tol."""
    diffs = parity(model, path, inputs)
    bad = {k: v for k, v in diffs.items() if not v < tol}
    if bad:
        raise AssertionError(f"ONNX parity failed (max abs diff >= {tol}): {bad}")
    return diffs


def export_random_model(name: str, path: str | Path, seed: int = 0) -> Path:
    """Export a random-weight model `name` with the shipped interface (for service tests)."""
    torch.manual_seed(seed)
    model = build_model(name)
    if model.spec.doconv:  # make the DO-Conv part non-trivial so folding is exercised
        with torch.no_grad():
            for m in model.modules():
                if getattr(m, "D", None) is not None:
                    m.D.normal_(0, 0.05)
    return export_onnx(model, path)


def load_checkpoint(path: str | Path) -> GGCNN2Net:
    """Model from a training checkpoint written by fsg.train.trainer (state dict + name)."""
    ck = torch.load(str(path), map_location="cpu", weights_only=False)
    cfg = ck.get("config") or {}
    model = build_model(ck["model_name"], cfg.get("doconv"), cfg.get("filters"))
    model.load_state_dict(ck["state_dict"])
    return model.eval()
