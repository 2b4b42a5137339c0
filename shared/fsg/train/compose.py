"""`fsg compose`: one FSG ONNX graph from two trained FSG networks, the grasp maps (quality, cos2,
sin2, width) of one and the height maps (height, height_logvar) of the other.

Why (docs/bench/ab_fsg_glass_erase_height_skip.md): in one shared trunk, glass erased from the
depth in training teaches the grasp maps to find glass by its colour, and the same erase biases the
height (a card looks like an erased glass to the depth). Two trunks keep both: the grasp trunk
trained with the erase, the height trunk without it. The composite is a plain ONNX model with the
service's contract (input "input" (N, 4, 300, 300), the six outputs by name), so the service, its
card reader and `fsg eval` run it unchanged. Inference costs the two networks together.

The composite takes the height network's input normalisation (its card's "input"). A grasp network
trained on the standardised colour input (`--rgb-norm standardise`) gets it inside the graph: the
standardisation is invariant to the global offset of GG-CNN's mean normalisation. Each channel
minus its own mean over the crop, then one spread over the three channels, floored at
`fsg.preprocess.RGB_STD_FLOOR`, as fsg.preprocess.normalise_input computes it (in float32 here
against float64 there: `composite_parity` measures the difference, 1.7e-4 on real scenes). The other
way round cannot be undone, and is refused. Needs onnx, not torch.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from fsg.digest import sha256_file

from .cards import write_card

GRASP_OUTPUTS = ("quality", "cos2", "sin2", "width")
HEIGHT_OUTPUTS = ("height", "height_logvar")
CHANNELS = ["depth", "r", "g", "b"]


class ComposeError(ValueError):
    """A pair of networks that cannot be composed; the message names the network and the field."""


def _load(path: str | Path, role: str, outputs: tuple[str, ...]):
    import onnx

    from fsg.train.evaluate import load_card

    path = Path(path)
    if not path.is_file():
        raise ComposeError(f"{role}: no ONNX file {path}")
    if not path.with_suffix(".json").is_file():
        raise ComposeError(f"{role}: no model card {path.with_suffix('.json')}")
    model = onnx.load(str(path))
    card = load_card(path)
    names = [o.name for o in model.graph.output]
    missing = [o for o in outputs if o not in names]
    if missing:
        raise ComposeError(f"{role}: {path.name} has no output {', '.join(missing)} (it has {', '.join(names)})")
    if [i.name for i in model.graph.input] != ["input"]:
        raise ComposeError(f"{role}: {path.name} must have one input named 'input'")
    if card.get("input", {}).get("channels") != CHANNELS:
        raise ComposeError(f"{role}: card input.channels must be {CHANNELS}, got {card.get('input', {}).get('channels')}")
    return model, card


def _rgb_norm(card: dict) -> str:
    from fsg.preprocess import rgb_normalisation

    return rgb_normalisation(card["input"])


def _standardise_nodes(src: str, dst: str, opset: int):
    """Nodes and initialisers that turn a mean-normalised input `src` (depth, r, g, b) into the
    standardised one `dst` (depth unchanged)."""
    from onnx import helper, numpy_helper

    from fsg.preprocess import RGB_STD_FLOOR

    p = "standardise/"
    inits = [numpy_helper.from_array(np.array(v, np.int64), p + k) for k, v in
             {"d0": [0], "d1": [1], "c4": [4], "ax1": [1], "ax123": [1, 2, 3]}.items()]
    inits.append(numpy_helper.from_array(np.array(RGB_STD_FLOOR, np.float32), p + "floor"))

    # the mean over (3, H, W): axes an input from opset 18, an attribute before
    var = (helper.make_node("ReduceMean", [p + "sq", p + "ax123"], [p + "var"], keepdims=1) if opset >= 18 else
           helper.make_node("ReduceMean", [p + "sq"], [p + "var"], axes=[1, 2, 3], keepdims=1))

    nodes = [
        helper.make_node("Slice", [src, p + "d0", p + "d1", p + "ax1"], [p + "depth"]),
        helper.make_node("Slice", [src, p + "d1", p + "c4", p + "ax1"], [p + "rgb"]),
        helper.make_node("GlobalAveragePool", [p + "rgb"], [p + "means"]),  # (N, 3, 1, 1)
        helper.make_node("Sub", [p + "rgb", p + "means"], [p + "centred"]),
        helper.make_node("Mul", [p + "centred", p + "centred"], [p + "sq"]),
        var,  # (N, 1, 1, 1): one spread over the three channels
        helper.make_node("Sqrt", [p + "var"], [p + "rms"]),
        helper.make_node("Max", [p + "rms", p + "floor"], [p + "spread"]),
        helper.make_node("Div", [p + "centred", p + "spread"], [p + "rgb_std"]),
        helper.make_node("Concat", [p + "depth", p + "rgb_std"], [dst], axis=1),
    ]
    return nodes, inits


def compose(grasp_path: str | Path, height_path: str | Path, out_path: str | Path, command: str = "") -> dict:
    """Write OUT.onnx (the grasp network's four grasp maps, the height network's two height maps)
    and OUT.json (the height network's card with both sources recorded); returns the card."""
    import onnx
    from onnx import compose as oc
    from onnx import helper

    grasp, gcard = _load(grasp_path, "grasp", GRASP_OUTPUTS)
    height, hcard = _load(height_path, "height", HEIGHT_OUTPUTS)
    for key in ("size", "ground_resolution_m"):
        if gcard["input"].get(key) != hcard["input"].get(key):
            raise ComposeError(f"grasp and height cards differ in input.{key}: {gcard['input'].get(key)} against "
                               f"{hcard['input'].get(key)}")
    for key in ("postprocess", "output"):
        if gcard.get(key) != hcard.get(key):
            raise ComposeError(f"grasp and height cards differ in {key}")
    gnorm, hnorm = _rgb_norm(gcard), _rgb_norm(hcard)
    if gnorm != hnorm and not (gnorm == "standardise" and hnorm == "scale_1_255_subtract_mean"):
        raise ComposeError(f"grasp input normalisation.rgb {gnorm!r} cannot be computed from the height network's "
                           f"{hnorm!r}")
    gd = {o.domain: o.version for o in grasp.opset_import}
    hd = {o.domain: o.version for o in height.opset_import}
    if gd != hd:
        raise ComposeError(f"grasp and height ONNX opsets differ: {gd} against {hd}")
    g = oc.add_prefix(grasp, "grasp/")
    h = oc.add_prefix(height, "height/")
    nodes, inits = [], []
    if gnorm != hnorm:
        nodes, inits = _standardise_nodes("input", "grasp/input", gd.get("", 17))
    else:
        nodes = [helper.make_node("Identity", ["input"], ["grasp/input"])]
    nodes.append(helper.make_node("Identity", ["input"], ["height/input"]))
    nodes += list(g.graph.node) + list(h.graph.node)
    out_info = {o.name: o for o in list(g.graph.output) + list(h.graph.output)}
    outputs = []
    for name, src in [(n, "grasp/" + n) for n in GRASP_OUTPUTS] + [(n, "height/" + n) for n in HEIGHT_OUTPUTS]:
        nodes.append(helper.make_node("Identity", [src], [name]))
        vi = copy.deepcopy(out_info[src])
        vi.name = name
        outputs.append(vi)
    graph_input = copy.deepcopy(height.graph.input[0])
    graph = helper.make_graph(nodes, "fsg_composite", [graph_input], outputs,
                              initializer=inits + list(g.graph.initializer) + list(h.graph.initializer))
    model = helper.make_model(graph, opset_imports=list(height.opset_import),
                              producer_name="fsg compose", ir_version=height.ir_version)
    onnx.checker.check_model(model)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(out))
    card = _card(hcard, gcard, Path(grasp_path), Path(height_path), out, command)
    write_card(card, out.with_suffix(".json"))
    return card


def _card(hcard: dict, gcard: dict, gpath: Path, hpath: Path, out: Path, command: str) -> dict:
    def source(card, path, maps):
        return {"maps": list(maps), "onnx": str(path), "onnx_sha256": sha256_file(path), "name": card.get("name"),
                "input_normalisation": card["input"].get("normalisation"), "training": card.get("training"),
                "metrics": card.get("metrics")}

    card = {k: v for k, v in hcard.items() if k not in ("metrics", "metrics_ood", "runtime", "training",
                                                       "onnx_sha256", "parity_max_abs", "command")}
    arch = dict(hcard.get("architecture") or {})
    arch["composite"] = ("two FSG trunks in one graph: quality, cos2, sin2 and width from the grasp network "
                         "(its colour input standardised in the graph where it was trained so), height and "
                         "height_logvar from the height network (fsg.train.compose)")
    card["architecture"] = arch
    gtr, htr = gcard.get("training") or {}, hcard.get("training") or {}
    card["training"] = {"composition": {"grasp": source(gcard, gpath, GRASP_OUTPUTS),
                                        "height": source(hcard, hpath, HEIGHT_OUTPUTS)},
                        "wall_time_s": round(float(gtr.get("wall_time_s", 0)) + float(htr.get("wall_time_s", 0)), 1),
                        "epochs": f"{gtr.get('epochs', '-')} + {htr.get('epochs', '-')}"}
    card["onnx_sha256"] = sha256_file(out)
    card["command"] = command
    return card


def composite_parity(composite: str | Path, grasp: str | Path, height: str | Path, inputs: list) -> float:
    """Max |difference| between the composite's outputs and its two sources run on their own
    normalisation, over `inputs` [(rgb uint8 (S, S, 3), depth m (S, S))]."""
    from fsg.ort_session import make_session
    from fsg.preprocess import normalise_input
    from fsg.train.evaluate import load_card

    worst = 0.0
    sessions = {}
    for p in (composite, grasp, height):
        sess, _, _ = make_session(p, "cpu", "fp32", 1)
        sessions[p] = (sess, [o.name for o in sess.get_outputs()], load_card(p))
    for rgb, depth in inputs:
        got = {}
        for p, (sess, names, card) in sessions.items():
            got[p] = dict(zip(names, sess.run(None, {"input": normalise_input(rgb, depth, card["input"])[None]})))
        for name in GRASP_OUTPUTS:
            worst = max(worst, float(np.abs(got[composite][name] - got[grasp][name]).max()))
        for name in HEIGHT_OUTPUTS:
            worst = max(worst, float(np.abs(got[composite][name] - got[height][name]).max()))
    return worst
