"""A pymavlink peer for `tfdqn sitl vehicle`: the reference implementation
checks each step of the protocol a ground station or companion would use.

Usage: peer.py HOST:PORT

Prints one JSON object per step ({"step", "ok", "detail"}) and exits 0 when
every step passed, 1 otherwise. Every wait is bounded.
"""

import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink
TIMEOUT_S = 5.0
failed = False


def report(step, ok, detail=None):
    global failed
    failed = failed or not ok
    print(json.dumps({"step": step, "ok": bool(ok), "detail": detail}), flush=True)
    if not ok:
        sys.exit(1)


def wait(conn, kind, cond=lambda m: True, timeout=TIMEOUT_S):
    deadline = time.time() + timeout
    while time.time() < deadline:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1 and cond(m):
            return m
    return None


def main():
    addr = sys.argv[1]
    conn = mavutil.mavlink_connection("udpout:" + addr, source_system=255, source_component=190)
    # A udpin-style vehicle only talks to peers that have spoken: say hello.
    conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)

    hb = wait(conn, "HEARTBEAT", lambda m: m.get_srcComponent() == 1)
    report("heartbeat", hb is not None and hb.type == mav.MAV_TYPE_QUADROTOR and hb.autopilot == mav.MAV_AUTOPILOT_PX4,
           hb and {"type": hb.type, "autopilot": hb.autopilot, "mavlink_version": hb.mavlink_version,
                   "protocol": 2 if conn.mavlink20() else 1})

    lp = wait(conn, "LOCAL_POSITION_NED")
    st = wait(conn, "SYS_STATUS")
    # On the ground: at home's level (NED z 0).
    report("telemetry", lp is not None and st is not None and abs(lp.z) < 1e-3,
           lp and {"x": lp.x, "y": lp.y, "z": lp.z, "time_boot_ms": lp.time_boot_ms})

    conn.mav.mission_request_list_send(1, 1, mav.MAV_MISSION_TYPE_FENCE)
    count = wait(conn, "MISSION_COUNT", lambda m: m.mission_type == mav.MAV_MISSION_TYPE_FENCE)
    items = []
    if count is not None:
        for seq in range(count.count):
            # Asked again each second (a datagram can be lost), until
            # TIMEOUT_S: a busy machine only makes it ask more often.
            item = None
            deadline = time.time() + TIMEOUT_S
            while item is None and time.time() < deadline:
                conn.mav.mission_request_int_send(1, 1, seq, mav.MAV_MISSION_TYPE_FENCE)
                item = wait(conn, "MISSION_ITEM_INT", lambda m, s=seq: m.seq == s, timeout=1.0)
            if item is None:
                break
            items.append(item)
        conn.mav.mission_ack_send(1, 1, mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_TYPE_FENCE)
    circles = [i for i in items if i.command == mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION]
    vertices = [i for i in items if i.command == mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION]
    report("fence", count is not None and len(items) == count.count and len(vertices) == 4 and len(circles) >= 1,
           {"count": count and count.count, "vertices": len(vertices),
            "circles": [{"x": c.x, "y": c.y, "z": c.z, "radius_m": c.param1, "frame": c.frame} for c in circles]})

    def command(cmd, *params):
        params = list(params) + [0.0] * (7 - len(params))
        conn.mav.command_long_send(1, 1, cmd, 0, *params)
        return wait(conn, "COMMAND_ACK", lambda m: m.command == cmd)

    ack = command(mav.MAV_CMD_DO_SET_SERVO, 1, 1500)
    report("unsupported_command", ack is not None and ack.result == mav.MAV_RESULT_UNSUPPORTED, ack and ack.result)

    ack = command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    armed = wait(conn, "HEARTBEAT", lambda m: m.get_srcComponent() == 1 and m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    report("arm", ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED and armed is not None, ack and ack.result)

    # The takeoff climbs from the ground (AUTO.TAKEOFF, main mode 4, sub 2)
    # and holds at the top (AUTO.LOITER, sub 3): offboard waits for that.
    ack = command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"), -lp.z)
    def auto(sub):
        return lambda m: m.get_srcComponent() == 1 and (m.custom_mode >> 16) & 0xFF == 4 \
            and (m.custom_mode >> 24) & 0xFF == sub
    climbing = wait(conn, "HEARTBEAT", auto(2))
    # A ground station's own HEARTBEAT meanwhile (a silent peer expires).
    holding = None
    deadline = time.time() + 3 * TIMEOUT_S
    while holding is None and time.time() < deadline:
        conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
        holding = wait(conn, "HEARTBEAT", auto(3), timeout=0.25)
    report("takeoff", ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED and climbing is not None
           and holding is not None, {"result": ack and ack.result, "climbed": climbing is not None,
                                     "holding": holding is not None})

    mask = 0x0DF8  # position only

    def setpoint(x, y, z):
        conn.mav.set_position_target_local_ned_send(0, 1, 1, mav.MAV_FRAME_LOCAL_NED, mask, x, y, z,
                                                    0, 0, 0, 0, 0, 0, 0, 0)

    # Offboard before any setpoint streamed is refused (PX4's rule).
    ack = command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
    refused = ack is not None and ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED

    # Stream hold setpoints until the vehicle has seen more than a second of them.
    start = wait(conn, "LOCAL_POSITION_NED")
    now = start
    deadline = time.time() + TIMEOUT_S
    while now is not None and now.time_boot_ms - start.time_boot_ms < 1500 and time.time() < deadline:
        setpoint(start.x, start.y, start.z)
        now = wait(conn, "LOCAL_POSITION_NED", timeout=1.0)
    ack = command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
    offboard = wait(conn, "HEARTBEAT", lambda m: m.get_srcComponent() == 1 and (m.custom_mode >> 16) & 0xFF == 6)
    report("offboard", refused and ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED and offboard is not None,
           {"refused_before_streaming": refused, "result": ack and ack.result})

    # Fly 10 m east (NED y), streaming the setpoint: the vehicle (a
    # multicopter in real time) accelerates, brakes and settles on it,
    # moving along y alone.
    target_y = start.y + 10.0
    moved = None
    deadline = time.time() + TIMEOUT_S
    fastest = 0.0
    while time.time() < deadline:
        setpoint(start.x, target_y, start.z)
        m = wait(conn, "LOCAL_POSITION_NED", timeout=1.0)
        if m is None:
            continue
        fastest = max(fastest, abs(m.vy))
        if abs(m.y - target_y) < 0.05 and abs(m.vy) < 0.05:
            moved = m
            break
    straight = moved is not None and abs(moved.x - start.x) < 1e-3 and abs(moved.z - start.z) < 1e-3
    report("move", straight and fastest > 1.0,
           moved and {"from_y": start.y, "to_y": moved.y, "fastest_m_s": fastest})
    return 0


if __name__ == "__main__":
    sys.exit(main())
