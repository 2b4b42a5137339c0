"""The one builder of a Zenoh session's configuration, for every part of the cell (the executor,
its client, the service's plan publisher, the tools). Keys come from fsg.keys; docs/architecture.md.

`zenoh` is imported inside the function: the core imports without it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence


def zenoh_config(mode: str = "peer", connect: Sequence[str] | None = None, listen: Sequence[str] | None = None,
                 multicast_scouting: bool = False):
    """A zenoh.Config. mode: "peer" or "client" (of a router); connect / listen: endpoints such as
    "tcp/127.0.0.1:7447". None leaves Zenoh's own default: no endpoint to connect to; a peer
    listens on a random port of every interface, a client does not listen. A list (even empty)
    is set as given. Multicast scouting is off unless asked for."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    if connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    return conf
