"""``cooptrack selfcheck``: encode and decode every cooptrack message, plain and signed.

A quick proof that the installed dialect, codec and signing work on this machine: each custom
message is built with boundary values, encoded, decoded and compared field by field; the signed
run uses a random key and also checks that a wrong key is rejected.
"""

from __future__ import annotations

import argparse
import secrets

import numpy as np

from tools.cli import EXIT_FAILED, EXIT_OK


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--quiet", action="store_true", help="print only the final line"
    )


def sample_messages() -> list:
    """One message of each cooptrack type with boundary values (max target id, extreme floats):
    ``(typed message or None, pymavlink message, origin)``; RUN_MANIFEST has no typed class."""
    from protocol import messages as m
    from protocol.dialect import mavlink_module
    from protocol.manifest import manifest_messages
    from protocol.units import GeoOrigin

    origin = GeoOrigin(40.7608, -111.8910, 1288.0)
    cov = np.diag([4.0, 9.0, 0.25, 1.0]) + 0.1
    typed = [
        m.TargetDetection(1e6, 2**32 - 1, 65534, -320.0, 239.5, 0),
        m.TargetEstimate(100.0, 65534, np.array([-500.0, 499.9]), np.array([5.0, -5.0]), cov, 99.9),
        m.PathClaim(0.1, 2**32 - 1, 1, 3.4e38, 255, m.NO_TARGET, np.array([0.0, 0.0])),
        m.PathOptions(0.1, 2**32 - 1, tuple(range(65527, 65535)), (3.4e38, -3.4e38) + (0.0,) * 6, m.NO_TARGET,
                      np.array([-500.0, 499.9])),
        m.GimbalClaim(2.0, 7, -1.5e3, 3, -90.0, 360.0, tuple(range(16)), tuple([250.0] * 16)),
        m.TrackerStatus(1.0, m.CooptrackMode.COOPERATIVE, *([2**32 - 1] * 7), 1000, 5, 1),
        m.TargetTruth(5.0, 0, np.array([123.4, -56.7]), np.array([0.0, 5.0])),
    ]
    manifest = manifest_messages({"seed": 2**32 - 1, "scenario": "x" * 1000}, mavlink_module())
    return [(t, t.to_mavlink(origin), origin) for t in typed] + [(None, manifest[0], origin)]


def _same_fields(a, b) -> list[str]:
    differ = []
    for name in a.get_fieldnames():
        va, vb = getattr(a, name), getattr(b, name)
        if not np.allclose(np.asarray(va, float), np.asarray(vb, float), rtol=1e-6, equal_nan=True):
            differ.append(name)
    return differ


def run(args: argparse.Namespace) -> int:
    from protocol.codec import Codec
    from protocol.signing import SigningConfig, wall_clock_timestamp

    key = secrets.token_bytes(32)
    signed = SigningConfig(key=key, link_id=1, timestamp_source=wall_clock_timestamp)
    wrong = SigningConfig(key=secrets.token_bytes(32), link_id=1, timestamp_source=wall_clock_timestamp)
    failures = 0
    for label, tx_signing, rx_signing in (("plain", None, None), ("signed", signed, signed)):
        sender, receiver = Codec(7, 191, tx_signing), Codec(9, 191, rx_signing)
        for _, msg, _ in sample_messages():
            data = sender.encode(msg)
            decoded = receiver.feed(data, end_of_packet=True)
            ok = len(decoded) == 1 and data[0] == 0xFD and not _same_fields(msg, decoded[0])
            failures += not ok
            if not args.quiet:
                print(f"{label:7s} {msg.get_type():18s} id {msg.id:5d} {len(data):4d} bytes  "
                      f"{'ok' if ok else 'FAILED'}")
    intruder, guard = Codec(7, 191, wrong), Codec(9, 191, signed)
    rejected = not guard.feed(intruder.encode(sample_messages()[0][1]), end_of_packet=True)
    failures += not rejected
    if not args.quiet:
        print(f"signed  wrong key rejected            {'ok' if rejected else 'FAILED'}")
    total = 2 * len(sample_messages()) + 1
    print(f"selfcheck: {total - failures} passed, {failures} failed")
    return EXIT_OK if failures == 0 else EXIT_FAILED
