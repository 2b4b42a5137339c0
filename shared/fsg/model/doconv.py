"""DO-Conv: depthwise over-parameterised convolution (Cao et al. 2020, arXiv:2006.12030).

A DO-Conv layer keeps two trainable tensors per convolution with an M x N kernel:
  D: (C_in, M*N, D_mul) the depthwise kernel (D_mul = M*N here), stored as an offset from the
     identity, so a fresh layer equals a plain convolution with weight W;
  W: (C_out, C_in, D_mul) the conventional kernel in the over-parameterised space.
The layer convolves with the composed kernel W'[o, c, k] = sum_d D[c, k, d] W[o, c, d]
("W' = D^T o W"), so at inference it is exactly one plain nn.Conv2d: `fold_doconv(model)`
replaces every DOConv2d by an nn.Conv2d carrying W' (computed in float64, then cast).
The over-parameterisation only changes the training dynamics, not the function class.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class DOConv2d(nn.Module):
    """Drop-in replacement for nn.Conv2d (groups = 1) with a depthwise over-parameterised kernel."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1,
                 padding: int = 0, dilation: int = 1, bias: bool = True):
        super().__init__()
        self.in_channels, self.out_channels = in_channels, out_channels
        self.kernel_size = (kernel_size, kernel_size)
        self.stride, self.padding, self.dilation = stride, padding, dilation
        mn = kernel_size * kernel_size
        self.d_mul = mn
        self.W = nn.Parameter(torch.empty(out_channels, in_channels, self.d_mul))
        # Same init as nn.Conv2d on the (out, in, M*N) view.
        nn.init.kaiming_uniform_(self.W, a=math.sqrt(5))
        if mn > 1:
            self.D = nn.Parameter(torch.zeros(in_channels, mn, self.d_mul))
            self.register_buffer("D_diag", torch.eye(mn).unsqueeze(0).repeat(in_channels, 1, 1),
                                 persistent=False)
        else:
            self.D = None
        if bias:
            fan_in = in_channels * mn
            bound = 1 / math.sqrt(fan_in)
            self.bias = nn.Parameter(torch.empty(out_channels).uniform_(-bound, bound))
        else:
            self.register_parameter("bias", None)

    def composed_weight(self, dtype: torch.dtype | None = None) -> torch.Tensor:
        """W' (C_out, C_in, M, N): the equivalent plain convolution kernel."""
        W = self.W if dtype is None else self.W.to(dtype)
        if self.D is None:
            w = W
        else:
            D = self.D + self.D_diag
            D = D if dtype is None else D.to(dtype)
            w = torch.einsum("cks,ocs->ock", D, W)
        return w.reshape(self.out_channels, self.in_channels, *self.kernel_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.conv2d(x, self.composed_weight(), self.bias, self.stride, self.padding, self.dilation)

    def to_conv2d(self) -> nn.Conv2d:
        """The plain convolution computing the same function (weights composed in float64)."""
        conv = nn.Conv2d(self.in_channels, self.out_channels, self.kernel_size, stride=self.stride,
                         padding=self.padding, dilation=self.dilation, bias=self.bias is not None)
        with torch.no_grad():
            conv.weight.copy_(self.composed_weight(torch.float64).to(self.W.dtype))
            if self.bias is not None:
                conv.bias.copy_(self.bias)
        return conv.to(self.W.device)

    def extra_repr(self) -> str:
        return (f"{self.in_channels}, {self.out_channels}, kernel_size={self.kernel_size}, "
                f"stride={self.stride}, padding={self.padding}, dilation={self.dilation}")


def fold_doconv(model: nn.Module) -> nn.Module:
    """Replace every DOConv2d in `model` (in place) by its equivalent nn.Conv2d; returns model."""
    for name, child in list(model.named_children()):
        if isinstance(child, DOConv2d):
            setattr(model, name, child.to_conv2d())
        else:
            fold_doconv(child)
    return model


def has_doconv(model: nn.Module) -> bool:
    return any(isinstance(m, DOConv2d) for m in model.modules())
