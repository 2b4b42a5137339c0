"""The one builder of a Zenoh session's configuration, for every part of the cell (the executor,
its client, the service's plan publisher, the tools). Keys come from fsg.keys; docs/architecture.md.

`zenoh` is imported inside the function: the core imports without it.

Security (TLS, mutual TLS, user/password authentication `transport.auth.usrpwd`, a router's
`access_control`) is Zenoh's own configuration: `config_file` (or, where a part is given none, the
environment variable FSG_ZENOH_CONFIG) names a JSON5 file of it, and the explicit settings (mode,
endpoints, scouting) are applied over it. README "Security" and deploy/zenoh/ show the cell's.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

CONFIG_ENV = "FSG_ZENOH_CONFIG"


class ZenohConfigError(ValueError):
    """A Zenoh config file that cannot be read or parsed (the message names the file)."""


def zenoh_config(mode: str = "peer", connect: Sequence[str] | None = None, listen: Sequence[str] | None = None,
                 multicast_scouting: bool = False, config_file: str | Path | None = None):
    """A zenoh.Config. mode: "peer" or "client" (of a router); connect / listen: endpoints such as
    "tcp/127.0.0.1:7447". None leaves Zenoh's own default: no endpoint to connect to; a peer
    listens on a random port of every interface, a client does not listen. A list (even empty)
    is set as given. Multicast scouting is off unless asked for. config_file: a Zenoh JSON5 file
    read first (default: $FSG_ZENOH_CONFIG when set), e.g. its `transport.auth.usrpwd` or
    `transport.link.tls` sections."""
    import zenoh

    path = config_file if config_file is not None else (os.environ.get(CONFIG_ENV) or None)
    if path:
        try:
            conf = zenoh.Config.from_file(str(path))
        except Exception as exc:  # noqa: BLE001 - zenoh raises its own error type
            raise ZenohConfigError(f"zenoh config {path}: {exc}") from None
    else:
        conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    if connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    return conf
