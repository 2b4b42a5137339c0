"""Torch networks (FSG, GG-CNN2 baselines), DO-Conv and ONNX export. Torch is imported here only."""

from .doconv import DOConv2d, fold_doconv, has_doconv
from .networks import (
                       HEIGHT_SCALE_M,
                       INPUT_SIZE,
                       LOGVAR_MAX,
                       LOGVAR_MIN,
                       MODEL_NAMES,
                       SPECS,
                       WIDTH_SCALE_PX,
                       GGCNN2Net,
                       ModelSpec,
                       architecture_summary,
                       build_model,
                       count_params,
                       gflops,
)

__all__ = ["DOConv2d", "fold_doconv", "has_doconv", "HEIGHT_SCALE_M", "INPUT_SIZE", "LOGVAR_MAX", "LOGVAR_MIN",
           "MODEL_NAMES", "SPECS", "WIDTH_SCALE_PX", "GGCNN2Net", "ModelSpec", "architecture_summary", "build_model",
           "count_params", "gflops"]
