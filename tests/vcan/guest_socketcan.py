"""In-guest check: python-can's socketcan interface sends and receives on vcan0.

Run inside the vcan guest (tests/vcan/guest-test.sh) with the .venv Python.
Two separate sockets on vcan0: one sends a fixed, varied set of frames
(standard and extended IDs, DLC 0..8, a remote frame), the other must receive
exactly those, in order, with the same ID, flags and data. The sent set is
written as JSON so the host can check that candump recorded the same frames.

    python guest_socketcan.py CHANNEL OUT_JSON
"""
import json
import sys
import time

import can


def frames():
    """The reference frames: deterministic, covering the classic-CAN cases."""
    out = []
    for dlc in range(9):  # standard IDs, every DLC
        out.append(can.Message(arbitration_id=0x100 + dlc, is_extended_id=False,
                               data=bytes((dlc * 17 + i) & 0xFF for i in range(dlc))))
    out.append(can.Message(arbitration_id=0x000, is_extended_id=False, data=b"\x01\x00"))  # NMT
    out.append(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"\xff" * 8))
    out.append(can.Message(arbitration_id=0x1ABCDEF0, is_extended_id=True,
                           data=b"\xde\xad\xbe\xef"))
    out.append(can.Message(arbitration_id=0x00000001, is_extended_id=True, data=b""))
    out.append(can.Message(arbitration_id=0x123, is_extended_id=False, is_remote_frame=True, dlc=4))
    return out


def same(a, b):
    return (a.arbitration_id == b.arbitration_id and a.is_extended_id == b.is_extended_id
            and a.is_remote_frame == b.is_remote_frame and a.dlc == b.dlc
            and (a.is_remote_frame or bytes(a.data) == bytes(b.data)))


def main(channel, out_json):
    ref = frames()
    with can.Bus(interface="socketcan", channel=channel, receive_own_messages=False) as rx, \
         can.Bus(interface="socketcan", channel=channel, receive_own_messages=False) as tx:
        t0 = time.monotonic()
        for m in ref:
            tx.send(m, timeout=1.0)
        got = []
        while len(got) < len(ref):
            m = rx.recv(timeout=5.0)
            if m is None:
                break
            got.append(m)
        # the sender's own socket must not see its frames (receive_own_messages=False)
        echo = tx.recv(timeout=0.2)
        dt = time.monotonic() - t0
    errors = []
    if len(got) != len(ref):
        errors.append(f"received {len(got)} of {len(ref)} frames")
    for i, (a, b) in enumerate(zip(ref, got)):
        if not same(a, b):
            errors.append(f"frame {i}: sent {a} received {b}")
    if echo is not None:
        errors.append(f"sender saw its own frame: {echo}")
    with open(out_json, "w") as f:
        json.dump([{"id": m.arbitration_id, "ext": m.is_extended_id, "rtr": m.is_remote_frame,
                    "dlc": m.dlc, "data": bytes(m.data).hex()} for m in ref], f, indent=1)
    for e in errors:
        print("guest_socketcan: FAIL:", e)
    print(f"guest_socketcan: {len(got)}/{len(ref)} frames round-tripped on {channel} "
          f"via socketcan in {dt:.2f} s" + ("" if errors else ", all equal"))
    return 1 if errors else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print(__doc__.strip(), file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1], sys.argv[2]))
