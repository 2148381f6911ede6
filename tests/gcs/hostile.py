"""A hostile ground station (pymavlink) beside the firmware's lockstep
flight: it sends setpoints stamped in the past, in the far future and with
its own clock, turns the vehicle's LOCAL_POSITION_NED and HEARTBEAT
streams off for itself, and floods it with parameter-list and
request-message commands, until the vehicle powers off or DURATION_S pass.
Before the firmware engages offboard its setpoints are the only ones; in
offboard they are another peer's, and must change nothing.

Usage: hostile.py HOST:PORT DURATION_S

Prints "ready" once it has spoken and heard the vehicle, then one JSON
summary: what it sent and what came back (bytes), and what it saw of the
tracker (its broadcasts, forwarded by the vehicle, and the vehicle's
POSITION_TARGET_LOCAL_NED). It stops 1 s after the
vehicle falls silent (it powered off).
"""

import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink


def count_tracker(data, tracker):
    """Counts, from the MAVLink 2 headers alone, what the ground station
    sees of the tracker: its HEARTBEATs, any NAMED_VALUEs and its shield
    counters (DEBUG_FLOAT_ARRAY TRK_SHIELD), component 191, forwarded by the
    vehicle; and the vehicle's POSITION_TARGET_LOCAL_NED."""
    i = 0
    while i + 12 <= len(data):
        if data[i] != 0xFD:
            i += 1
            continue
        length, incompat, comp = data[i + 1], data[i + 2], data[i + 6]
        msg_id = int.from_bytes(data[i + 7:i + 10], "little")
        if comp == 191 and msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            tracker["heartbeats"] += 1
        elif comp == 191 and msg_id in (mav.MAVLINK_MSG_ID_NAMED_VALUE_INT, mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT):
            tracker["values"] += 1
        elif comp == 191 and msg_id == mav.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY:
            tracker["shield_reports"] += 1
        elif comp == 1 and msg_id == mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            tracker["position_targets"] += 1
        i += 12 + length + (13 if incompat & 1 else 0)


def main():
    addr, duration = sys.argv[1], float(sys.argv[2])
    conn = mavutil.mavlink_connection("udpout:" + addr, source_system=255, source_component=190)
    sent = {"setpoints": 0, "intervals": 0, "param_lists": 0, "requests": 0, "bytes": 0}
    got = {"bytes": 0, "datagrams": 0}
    tracker = {"heartbeats": 0, "values": 0, "shield_reports": 0, "position_targets": 0}
    mask = 0x0DF8
    deadline = time.time() + duration
    conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
    if conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is None:
        print(json.dumps({"error": "no heartbeat from the vehicle"}), flush=True)
        return 1
    print("ready", flush=True)
    # From here on, what comes back is only counted, not parsed: pymavlink's
    # parser could not keep up with a lockstep vehicle's thousands of ticks
    # a second, and this peer must keep talking through the whole flight.
    conn.port.setblocking(False)
    t0 = heard = time.time()
    i = 0
    while time.time() < deadline and time.time() - heard < 1.0:
        i += 1
        # Its HEARTBEAT with every round, as a ground station's 1 Hz one in
        # lockstep's fast vehicle time: a peer silent for PEER_TIMEOUT_MS of
        # vehicle time expires, and comes back of no known kind until its
        # next HEARTBEAT says it is a ground station (which is what gets the
        # tracker's forwarded traffic and the vehicle's setpoint).
        conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
        guess_ms = int((time.time() - t0) * 1000)
        for stamp in (0, 0xFFFFFFF0, guess_ms):
            conn.mav.set_position_target_local_ned_send(stamp, 1, 1, mav.MAV_FRAME_LOCAL_NED, mask,
                                                        0.0, 0.0, -40.0, 0, 0, 0, 0, 0, 0, 0, 0)
            sent["setpoints"] += 1
        if i % 10 == 0:
            for msg_id in (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mav.MAVLINK_MSG_ID_HEARTBEAT):
                conn.mav.command_long_send(1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, -1, 0, 0, 0, 0, 0)
                sent["intervals"] += 1
        for _ in range(3):
            conn.mav.param_request_list_send(1, 1)
            conn.mav.command_long_send(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                       mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
            sent["param_lists"] += 1
            sent["requests"] += 1
        while True:
            try:
                data = conn.port.recv(65536)
            except (BlockingIOError, ConnectionRefusedError):
                break
            got["datagrams"] += 1
            got["bytes"] += len(data)
            count_tracker(data, tracker)
            heard = time.time()
        time.sleep(0.005)
    sent["bytes"] = conn.mav.total_bytes_sent
    print(json.dumps({"sent": sent, "received": got, "tracker": tracker}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
