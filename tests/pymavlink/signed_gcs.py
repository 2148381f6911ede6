"""A ground station with the signing key, and a stranger without it, in
pymavlink against `tfdqn sitl vehicle --signing-key-file --remote`.

Usage: signed_gcs.py KEY_HEX

Prints `listening PORT` first (the UDP port the vehicle must be given as
`--remote`), then one JSON summary:

- the ground station (MAVLink 2 signing with KEY_HEX, nothing unsigned
  accepted) verifies the vehicle's greeting heartbeat, stamped from the
  vehicle's wall-clock epoch, which pymavlink holds to its own clock;
- the stranger (no key, its own socket) sends a heartbeat, an arm command,
  a PARAM_SET of COM_OF_LOSS_T, a setpoint and DO_SET_MODE offboard;
- the ground station then reads COM_OF_LOSS_T back and arms, signed.

The vehicle handles datagrams one at a time, in arrival order, on one
socket, so by the time the ground station has its answer the stranger's
frames were handled and any reply to them is already in the stranger's
socket: it is read without waiting. Every wait is bounded.
"""

import json
import os
import socket
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink
key = bytes.fromhex(sys.argv[1])
TIMEOUT_S = 10.0
PARAM = "COM_OF_LOSS_T"

sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", 0))
port = sock.getsockname()[1]
sock.close()
gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
refused_from_vehicle = []


def refuse(_mav, msg_id):
    """Unsigned or badly signed frames from the vehicle: noted, refused."""
    refused_from_vehicle.append(msg_id)
    return False


gcs.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=refuse)
print(f"listening {port}", flush=True)


def wait(conn, kind, cond=lambda m: True):
    deadline = time.time() + TIMEOUT_S
    while time.time() < deadline:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1 and cond(m):
            return m
    return None


def param_value(m):
    return m.param_id.rstrip("\x00") == PARAM


summary = {}
hb = wait(gcs, "HEARTBEAT", lambda m: m.get_srcComponent() == 1)
summary["heartbeat_signed"] = hb is not None and hb.get_signed()
if hb is None:
    print(json.dumps(summary), flush=True)
    sys.exit(1)
gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
vehicle = next(iter(gcs.clients))

stranger = mavutil.mavlink_connection(f"udpout:{vehicle[0]}:{vehicle[1]}", source_system=254, source_component=190)
stranger.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
stranger.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
stranger.mav.param_set_send(1, 1, PARAM.encode(), 2.5, mav.MAV_PARAM_TYPE_REAL32)
stranger.mav.set_position_target_local_ned_send(0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0x0DF8, 0, 0, -20,
                                                0, 0, 0, 0, 0, 0, 0, 0)
stranger.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6,
                               0, 0, 0, 0, 0)
summary["stranger_sent"] = 5

gcs.mav.param_request_read_send(1, 1, PARAM.encode(), -1)
value = wait(gcs, "PARAM_VALUE", param_value)
summary["param_after_stranger"] = value and value.param_value
stranger_datagrams = 0
while True:
    try:
        stranger.port.recvfrom(65536)
        stranger_datagrams += 1
    except BlockingIOError:
        break
summary["stranger_received"] = stranger_datagrams

gcs.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
ack = wait(gcs, "COMMAND_ACK", lambda m: m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM)
summary["signed_arm"] = ack and ack.result
summary["signed_arm_ack_signed"] = ack is not None and ack.get_signed()
sig = gcs.mav.signing
summary["signing"] = {
    "good": sig.goodsig_count,
    "bad": sig.badsig_count,
    "refused": len(refused_from_vehicle),
}
print(json.dumps(summary), flush=True)
