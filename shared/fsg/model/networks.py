"""FSG network and the GG-CNN2 baselines (torch).

Structure (GG-CNN2, Morrison et al. 2019), input (N, C, 300, 300), outputs (N, 1, 300, 300):
  conv 11x11 (C -> f0) ReLU, conv 5x5 (f0 -> f0) ReLU, maxpool 2,
  conv 5x5 (f0 -> f1) ReLU, conv 5x5 (f1 -> f1) ReLU, maxpool 2,
  dilated conv 5x5 d=2 (f1 -> f2) ReLU, dilated conv 5x5 d=4 (f2 -> f2) ReLU,
  bilinear upsample x2 + conv 3x3 (f2 -> f3) ReLU, bilinear upsample x2 + conv 3x3 (f3 -> f3) ReLU,
  1x1 heads: quality, cos2, sin2, width (and height, height_logvar for FSG).
GG-CNN2 filters are (16, 16, 32, 16); FSG (paper Sec. III-E) widens layers 3-4 to 32 and the
dilated layers to 64: (16, 32, 64, 16), and trains its 3x3+ convolutions as DO-Conv.

Outputs: quality (unbounded, ~0..1), cos2 / sin2 (~-1..1; angle = 0.5 atan2(sin2, cos2)),
width in [0, 1] (x width_scale_px = pixels), height in [0, 1] (x height_scale_m = metres above
the table). In eval mode width and height are clamped to [0, 1]; in training they are linear so
the MSE gradient is never cut. FSG's height_logvar is the log-variance of the normalised height
(height_m / HEIGHT_SCALE_M): sigma_m = exp(0.5 * height_logvar) * HEIGHT_SCALE_M; clamped in eval
mode to [LOGVAR_MIN, LOGVAR_MAX] (sigma 0.2 mm .. 0.54 m).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import torch
from torch import nn

from .doconv import DOConv2d

#: Scale of the height head: height_m = output * HEIGHT_SCALE_M (objects up to 0.2 m).
HEIGHT_SCALE_M = 0.2
#: Scale of the width head (GG-CNN): width_px = output * WIDTH_SCALE_PX.
WIDTH_SCALE_PX = 150.0
INPUT_SIZE = 300
#: Eval-mode range of height_logvar (log-variance of height_m / HEIGHT_SCALE_M).
LOGVAR_MIN, LOGVAR_MAX = -14.0, 2.0


@dataclass(frozen=True)
class ModelSpec:
    name: str
    in_channels: int
    channels: tuple[str, ...]
    filters: tuple[int, int, int, int]
    heads: tuple[str, ...]
    doconv: bool
    description: str = ""
    extra: dict = field(default_factory=dict)


HEADS4 = ("quality", "cos2", "sin2", "width")
SPECS: dict[str, ModelSpec] = {
    "fsg": ModelSpec("fsg", 4, ("depth", "r", "g", "b"), (16, 32, 64, 16), HEADS4 + ("height", "height_logvar"),
                     True, "FSG: GG-CNN2 structure, filters 16/32/64/16, 5 heads (paper Sec. III-E) "
                           "+ the height's log-variance"),
    "ggcnn2-rgbd": ModelSpec("ggcnn2-rgbd", 4, ("depth", "r", "g", "b"), (16, 16, 32, 16), HEADS4, False,
                             "GG-CNN2 (16/16/32/16) on RGB-D"),
    "ggcnn2-depth": ModelSpec("ggcnn2-depth", 1, ("depth",), (16, 16, 32, 16), HEADS4, False,
                              "GG-CNN2 (16/16/32/16) on depth only (original GG-CNN2)"),
}
MODEL_NAMES = tuple(SPECS)


class GGCNN2Net(nn.Module):
    """GG-CNN2-structured fully convolutional grasp network; `heads` picks the 1x1 output maps."""

    def __init__(self, spec: ModelSpec):
        super().__init__()
        self.spec = spec
        f0, f1, f2, f3 = spec.filters
        Conv = DOConv2d if spec.doconv else nn.Conv2d

        def conv(cin, cout, k, d=1):
            return Conv(cin, cout, k, stride=1, padding=(k // 2) * d, dilation=d, bias=True)

        self.features = nn.Sequential(
            conv(spec.in_channels, f0, 11), nn.ReLU(inplace=True),
            conv(f0, f0, 5), nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=2, stride=2),
            conv(f0, f1, 5), nn.ReLU(inplace=True),
            conv(f1, f1, 5), nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=2, stride=2),
            conv(f1, f2, 5, d=2), nn.ReLU(inplace=True),
            conv(f2, f2, 5, d=4), nn.ReLU(inplace=True),
            nn.UpsamplingBilinear2d(scale_factor=2),
            conv(f2, f3, 3), nn.ReLU(inplace=True),
            nn.UpsamplingBilinear2d(scale_factor=2),
            conv(f3, f3, 3), nn.ReLU(inplace=True),
        )
        self.heads = nn.ModuleDict({h: nn.Conv2d(f3, 1, kernel_size=1) for h in spec.heads})
        for m in self.modules():  # GG-CNN2 init for plain convs: xavier_uniform
            if isinstance(m, nn.Conv2d):
                nn.init.xavier_uniform_(m.weight, gain=1)

    @property
    def output_names(self) -> tuple[str, ...]:
        return self.spec.heads

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        f = self.features(x)
        out = []
        for name in self.spec.heads:
            # the log-variance head reads detached features: its NLL trains that head alone and
            # never the shared trunk (an NLL through the trunk drowned the maps' MSE: FSG's
            # quality map stayed flat, 0 % top-1 after 10 epochs of session 4's first run)
            y = self.heads[name](f.detach() if name == "height_logvar" else f)
            if not self.training and name in ("width", "height"):
                y = y.clamp(0.0, 1.0)
            elif not self.training and name == "height_logvar":
                y = y.clamp(LOGVAR_MIN, LOGVAR_MAX)
            out.append(y)
        return tuple(out)


def run_spec(name: str, doconv: bool | None = None, filters: tuple[int, ...] | list[int] | None = None) -> ModelSpec:
    """The spec of `name` with a run's overrides: doconv (the A/B of FSG with plain convolutions)
    and filters (f0, f1, f2, f3 of the module docstring: a wider or narrower trunk)."""
    if name not in SPECS:
        raise ValueError(f"model name must be one of {list(SPECS)}, got {name!r}")
    spec = SPECS[name] if doconv is None else replace(SPECS[name], doconv=bool(doconv))
    if filters is not None:
        f = tuple(int(x) for x in filters)
        if len(f) != 4 or any(x < 1 or x > 512 for x in f):
            raise ValueError(f"filters must be 4 channel counts (f0, f1, f2, f3) of 1..512, got {list(filters)}")
        spec = replace(spec, filters=f)
    return spec


def build_model(name: str, doconv: bool | None = None, filters: tuple[int, ...] | list[int] | None = None) -> GGCNN2Net:
    """Build "fsg", "ggcnn2-rgbd" or "ggcnn2-depth" (fresh random weights), with `run_spec`'s overrides."""
    return GGCNN2Net(run_spec(name, doconv, filters))


def count_params(model: nn.Module) -> int:
    return int(sum(p.numel() for p in model.parameters()))


def inference_param_count(name: str) -> int:
    """Parameters of the folded (inference) network: DO-Conv extras do not count."""
    from .doconv import fold_doconv

    return count_params(fold_doconv(build_model(name)))


def gflops(model: nn.Module, size: int = INPUT_SIZE) -> float:
    """Forward GFLOP (2 x multiply-accumulates of conv layers) for one size x size image."""
    total = 0

    def hook(mod, inp, out):
        nonlocal total
        if isinstance(mod, (nn.Conv2d, DOConv2d)):
            k = mod.kernel_size[0] * mod.kernel_size[1]
            total += 2 * out.numel() * mod.in_channels * k

    hs = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, (nn.Conv2d, DOConv2d))]
    try:
        with torch.no_grad():
            model.eval()
            model(torch.zeros(1, model.spec.in_channels, size, size))
    finally:
        for h in hs:
            h.remove()
    return total / 1e9


def architecture_summary(name: str, doconv: bool | None = None, filters: tuple[int, ...] | None = None) -> dict:
    """Architecture block of the model card: layers, filters, params (inference), GFLOP at 300x300;
    `doconv`, `filters` as build_model (the run's choices; None: the spec's)."""
    from .doconv import fold_doconv

    spec = run_spec(name, doconv, filters)
    m = fold_doconv(build_model(name, doconv, filters))
    f0, f1, f2, f3 = spec.filters
    return {
        "family": "GG-CNN2",
        "description": spec.description + (", DO-Conv in training (folded for inference)" if spec.doconv
                                           else ", plain convolutions")
        + ("" if spec.filters == SPECS[name].filters else f", filters {'/'.join(map(str, spec.filters))} (not the spec's)"),
        "filters": list(spec.filters),
        "layers": [
            f"conv11x11 {spec.in_channels}->{f0}", f"conv5x5 {f0}->{f0}", "maxpool2",
            f"conv5x5 {f0}->{f1}", f"conv5x5 {f1}->{f1}", "maxpool2",
            f"conv5x5 d2 {f1}->{f2}", f"conv5x5 d4 {f2}->{f2}",
            f"upsample2 bilinear + conv3x3 {f2}->{f3}", f"upsample2 bilinear + conv3x3 {f3}->{f3}",
            "heads 1x1: " + ", ".join(spec.heads),
        ],
        "doconv_in_training": spec.doconv,
        "params": count_params(m),
        "params_training": count_params(build_model(name, doconv, filters)),
        "gflop_300x300": round(gflops(m), 3),
    }
