"""`fsg serve`: the inference service under uvicorn. (`fsg bench serve`, the service's latency
benchmark, is a tool: fsg_tools.bench.serve_bench.) Settings come from the environment (FSG_*, see settings.py);
the flags below override them."""

from __future__ import annotations

from fsg.ort_session import add_runtime_args


def register(subparsers) -> None:
    p = subparsers.add_parser("serve", help="run the inference service (POST /grasp) under uvicorn")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--models", default=None, help="model directory (<name>.onnx + <name>.json); env FSG_MODELS_DIR")
    p.add_argument("--model", action="append", dest="names", default=None,
                   help="serve only this model (repeatable; default: every card in the directory)")
    p.add_argument("--workers", type=int, default=None, help="requests processed at once (env FSG_WORKERS)")
    p.add_argument("--queue", type=int, default=None, help="requests that may wait (env FSG_QUEUE_SIZE)")
    p.add_argument("--threads", type=int, default=None, help="onnxruntime intra-op threads, 0 = default")
    add_runtime_args(p, None, None, env=True)
    p.add_argument("--cell", default=None, help="cell name of the Zenoh keys (env FSG_CELL)")
    p.add_argument("--no-execute", action="store_true", help="disable execute=true (no Zenoh session)")
    p.add_argument("--zenoh-connect", action="append", default=None, help="Zenoh endpoint to connect to")
    p.add_argument("--zenoh-listen", action="append", default=None, help="Zenoh endpoint to listen on")
    p.add_argument("--log-level", default=None)
    p.set_defaults(func=_serve)


def _serve(args) -> int:
    import uvicorn
    from pydantic import ValidationError

    from .app import create_app
    from .serving import uvicorn_options
    from .settings import Settings, settings_error

    over = {}
    for flag, key in (("models", "models_dir"), ("names", "models"), ("workers", "workers"), ("queue", "queue_size"),
                      ("threads", "intra_op_threads"), ("provider", "provider"), ("precision", "precision"),
                      ("cell", "cell"), ("zenoh_connect", "zenoh_connect"),
                      ("zenoh_listen", "zenoh_listen"), ("log_level", "log_level")):
        v = getattr(args, flag)
        if v is not None:
            over[key] = v
    if args.no_execute:
        over["execute_enabled"] = False
    try:
        settings = Settings(**over)
    except ValidationError as exc:
        raise SystemExit(f"fsg serve: {settings_error(exc)}") from None
    uvicorn.run(create_app(settings), host=args.host, port=args.port, log_level="warning", access_log=False,
                **uvicorn_options(settings))  # connection timeouts and limits, TLS
    return 0
