"""A Zenoh peer nobody configured, on PyPI's own Zenoh (eclipse-zenoh), not the project's.

It dials ENDPOINT, subscribes to every key and to every liveliness token (the iceoryx2
link's offers), and for SECONDS writes garbage on every channel key it learnt and on those
named in KEYS_FILE (keys a stranger saw in an earlier run of the same graph); without
KEYS_FILE it only listens. With
`--tls CA CERT KEY` (CERT and KEY may be "-") it speaks TLS as a lab host would.

Prints one line: `peers P received N channels C injected M` (P: the most peers it was
joined to at once), then the channel keys it saw,
one per line.

    python zenoh_stranger.py ENDPOINT SECONDS [KEYS_FILE] [--tls CA CERT KEY]
"""

import json
import sys
import time

import zenoh


def main() -> None:
    args = sys.argv[1:]
    tls = None
    if "--tls" in args:
        i = args.index("--tls")
        tls, args = args[i + 1 : i + 4], args[:i]
    endpoint, seconds = args[0], float(args[1])
    known = set()
    if len(args) > 2:
        with open(args[2]) as f:
            known = {line.strip() for line in f if line.strip()}

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    if tls:
        ca, cert, key = tls
        link = {"root_ca_certificate": ca, "verify_name_on_connect": False}
        if cert != "-":
            link.update(connect_certificate=cert, connect_private_key=key, enable_mtls=True)
        conf.insert_json5("transport/link/tls", json.dumps(link))

    received = 0
    channels = set()

    def seen(sample) -> None:
        nonlocal received
        received += 1
        key = str(sample.key_expr)
        if "/channel/" in key:
            channels.add(key)

    def offered(sample) -> None:
        nonlocal received
        received += 1

    session = zenoh.open(conf)
    # What others sent: its own puts are not counted.
    session.declare_subscriber("**", seen, allowed_origin=zenoh.Locality.REMOTE)
    session.liveliness().declare_subscriber("**", offered, history=True)
    injected = 0
    peers = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        # The most peers it was joined to at once (the graph may end before it does).
        peers = max(peers, len(list(session.info.peers_zid())))
        # Only asked to inject (a KEYS_FILE): a stranger that only listens leaves the run whole.
        for key in sorted(channels | known) if len(args) > 2 else []:
            session.put(key, b"\xff" * 64, allowed_destination=zenoh.Locality.REMOTE)
            injected += 1
        time.sleep(0.05)
    print(f"peers {peers} received {received} channels {len(channels)} injected {injected}")
    for key in sorted(channels):
        print(key)
    session.close()


if __name__ == "__main__":
    main()
