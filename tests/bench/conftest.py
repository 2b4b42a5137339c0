"""Fixtures of the benchmark tests: random-weight models of the shipped interface."""

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def random_models(tmp_path_factory) -> Path:
    """Random-weight models of the shipped interface, exported at test time (not a fake)."""
    pytest.importorskip("torch")
    from fsg.digest import sha256_file
    from fsg.model.export import export_random_model
    from fsg.train.cards import base_card, write_card

    d = tmp_path_factory.mktemp("models")
    for i, name in enumerate(("fsg", "ggcnn2-rgbd", "ggcnn2-depth")):
        export_random_model(name, d / f"{name}.onnx", seed=i)
        card = base_card(name, "random-test")
        card["onnx_sha256"] = sha256_file(d / f"{name}.onnx")
        write_card(card, d / f"{name}.json")
    return d
