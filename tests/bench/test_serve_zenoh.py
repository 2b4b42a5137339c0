"""`fsg bench serve --transport zenoh` on small settings: real service processes (uvicorn,
onnxruntime, the grasp queryable on loopback Zenoh peers), 1 and 2 replicas, HTTP beside."""

import json

from fsg_tools.bench import serve_zenoh


def test_serve_bench_over_zenoh_with_one_and_two_replicas(random_models, tmp_path):
    out = tmp_path / "z.json"
    res = serve_zenoh.run(random_models, "ggcnn2-depth", requests=4, concurrencies=(1, 2), replica_counts=(1, 2),
                          threads=1, json_path=str(out), show=False)
    saved = json.loads(out.read_text())
    assert saved == json.loads(json.dumps(res))
    assert (saved["query_target"], saved["consolidation"]) == ("BEST_MATCHING", "NONE")
    one, two = saved["configs"]
    assert (one["replicas"], one["spread"], two["replicas"], two["spread"]) == (1, False, 2, True)
    for lv in one["zenoh"] + one["http"] + two["zenoh"]:
        assert lv["n"] == 4 and not lv["errors"] and lv["p50"] <= lv["p95"] and lv["throughput_rps"] > 0
        assert lv["p50"] >= lv["server_stage_p50_ms"]["inference"]
    assert [lv["replicas"] for lv in one["zenoh"]] == [{"r0": 4}, {"r0": 4}]
    assert not two["http"]  # several replicas behind one HTTP port need a proxy
    for lv in two["zenoh"]:  # spread round robin: both replicas answer
        assert lv["replicas"] == {"r0": 2, "r1": 2}
    table = serve_zenoh.format_table(res)
    assert "BEST_MATCHING" in table and table.count(" zenoh ") == 4 and table.count(" http ") == 2


def test_serve_bench_cli_refuses_zero_replicas(capsys):
    from fsg.cli import main

    assert main(["bench", "serve", "--transport", "zenoh", "--replicas", "0"]) == 2
    assert "--replicas" in capsys.readouterr().err
