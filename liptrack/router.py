"""``liptrack router``: a Zenoh router from the Zenoh library itself, for machines
without ``zenohd`` (tests, a laptop). Loopback only unless told otherwise."""

from __future__ import annotations

import json
import logging
import threading

import zenoh

log = logging.getLogger("router")


def router_config(listen: list[str], connect: list[str], config_file: str | None = None) -> zenoh.Config:
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    conf.insert_json5("mode", json.dumps("router"))
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("timestamping/enabled", json.dumps({"router": True, "peer": True, "client": True}))
    return conf


def main(listen: list[str], connect: list[str], stop: threading.Event, config_file: str | None = None) -> int:
    with zenoh.open(router_config(listen, connect, config_file)) as s:
        log.info("router %s listening on %s", s.zid(), ", ".join(listen))
        print(f"zenoh router listening on {', '.join(listen)}", flush=True)
        stop.wait()
    return 0
