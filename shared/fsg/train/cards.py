"""Model cards (models/<name>.json): what the service needs to run a model, and how it was made."""

from __future__ import annotations

import json
from pathlib import Path

from fsg.model import HEIGHT_SCALE_M, SPECS, WIDTH_SCALE_PX
from fsg.postprocess import HEIGHT_SIGMA_ENCODING

CARD_VERSION = "1"


def base_card(name: str, version: str = "1.0.0", doconv: bool | None = None, rgb_norm: str = "mean",
              filters: tuple[int, ...] | None = None) -> dict:
    from fsg.model import architecture_summary
    from fsg.postprocess import DEFAULT_POSTPROCESS

    from .trainer import input_spec

    spec = SPECS[name]
    return {
        "name": name,
        "version": version,
        "card_version": CARD_VERSION,
        "architecture": architecture_summary(name, doconv, filters),
        "input": input_spec(name, rgb_norm),
        "output": {
            "maps": list(spec.heads),
            "shape": [1, 300, 300],
            "width_scale_px": WIDTH_SCALE_PX,
            "height_scale_m": HEIGHT_SCALE_M if "height" in spec.heads else None,
            # how the decoder reads the height's spread: sigma_m = exp(0.5 * height_logvar) * height_scale_m
            "height_sigma": HEIGHT_SIGMA_ENCODING if "height_logvar" in spec.heads else None,
            "angle": "cos2/sin2 -> 0.5*atan2(sin2, cos2)",
            "note": "width px = width * width_scale_px; height m above the table = height * height_scale_m; "
                    "width and height clamped to [0, 1] in the graph"
                    + ("; height_logvar = log-variance of height (normalised), clamped to [-14, 2]"
                       if "height_logvar" in spec.heads else ""),
        },
        "postprocess": dict(DEFAULT_POSTPROCESS),
    }


def write_card(card: dict, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(card, indent=2, sort_keys=False) + "\n")
    return p


def read_card(path: str | Path) -> dict:
    return json.loads(Path(path).read_text())
