"""Child process of test_zenoh_transport: publishes N commands over Zenoh, then waits for EOF.

Usage: python zenoh_child.py <endpoint> <session_id> <n_messages>
"""

import sys
import time

from telerehab.link.codec import encode
from telerehab.link.keys import command_key
from telerehab.link.messages import SCHEMA_VERSION, CommandFlags, CommandMsg
from telerehab.link.zenoh_transport import ZenohConfig, ZenohTransport


def main() -> int:
    endpoint, session_id, n_messages = sys.argv[1], sys.argv[2], int(sys.argv[3])
    key = command_key(session_id)
    with ZenohTransport(ZenohConfig("peer", (), (endpoint,))) as transport:
        transport.advertise(key, "block")
        transport.wait_matched(key, timeout_s=10.0)
        for seq in range(n_messages):
            msg = CommandMsg(
                SCHEMA_VERSION,
                session_id,
                seq,
                seq,
                seq * 1e-3,
                time.time_ns(),
                0.001 * (seq % 100),
                0.0,
                0.0,
                0.0,
                int(CommandFlags.ENABLE),
            )
            transport.publish(key, encode(msg))
        print(f"sent {n_messages}", flush=True)
        sys.stdin.read()  # the parent closes our stdin once it has everything
    return 0


if __name__ == "__main__":
    sys.exit(main())
