"""MAVProxy (pinned in setup.sh), non-interactively, downloads a real
city's fence from `tfdqn sitl vehicle`: the arena's corners (inclusion
vertices, 5001), and every building over a polygon as an exclusion
polygon (5002: consecutive vertices, param1 the vertex count, the roof's
height in z), in latitude and longitude over the city's bounding box (each
polygon's own box meets it: a building the window cuts is kept whole).

Usage: mavproxy_fence.py HOST:PORT WORKDIR SOUTH,WEST,NORTH,EAST POLYGONS

Prints one JSON object per step ({"step", "ok", "detail"}); exits 1 at the
first failed step.
"""

import json
import os
import queue
import re
import subprocess
import sys
import threading
import time

# A fence of a thousand items, each asked for and answered in turn.
TIMEOUT_S = 60.0


def report(step, ok, detail=None):
    print(json.dumps({"step": step, "ok": bool(ok), "detail": detail}), flush=True)
    if not ok:
        sys.exit(1)


def polygons_of(items):
    """The exclusion polygons among `items` (command, lat, lon, z, p1), as
    lists of vertices; None if a polygon's vertices disagree on its count
    or its height."""
    polygons, run = [], []
    for command, lat, lon, z, p1 in items:
        if command != 5002:
            continue
        if run and (p1 != run[0][4] or z != run[0][3]):
            return None
        run.append((command, lat, lon, z, p1))
        if len(run) == int(p1):
            polygons.append(run)
            run = []
    return None if run else polygons


def main():
    addr, workdir, bbox, expected = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    south, west, north, east = (float(v) for v in bbox.split(","))
    mavproxy = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
    proc = subprocess.Popen(
        [sys.executable, mavproxy, f"--master=udpout:{addr}", "--source-system=255", "--nowait",
         "--default-modules=", "--load-module=fence"],
        cwd=workdir, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = queue.Queue()
    seen = []
    threading.Thread(target=lambda: [lines.put(l.rstrip("\n")) for l in proc.stdout], daemon=True).start()

    def expect(pattern, timeout):
        """The first new output line matching `pattern`, or None."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            try:
                line = lines.get(timeout=0.1)
            except queue.Empty:
                continue
            seen.append(line)
            m = re.search(pattern, line)
            if m:
                return m
        return None

    try:
        report("connect", expect(r"Detected vehicle 1:1", 10.0) is not None)
        proc.stdin.write("fence list\n")
        proc.stdin.flush()
        t0 = time.time()
        # The listing is printed once the whole fence has arrived.
        items = []
        first = expect(r"^(500[124]) \d+ ([-\d.]+) ([-\d.]+) ([-\d.]+) p1=([-\d.]+)", TIMEOUT_S)
        if first:
            items.append([float(g) for g in first.groups()])
            while True:
                m = expect(r"^(500[124]) \d+ ([-\d.]+) ([-\d.]+) ([-\d.]+) p1=([-\d.]+)", 2.0)
                if not m:
                    break
                items.append([float(g) for g in m.groups()])
        polygons = polygons_of(items) or []
        inside = all(min(i[1] for i in p) <= north and max(i[1] for i in p) >= south
                     and min(i[2] for i in p) <= east and max(i[2] for i in p) >= west
                     for p in polygons)
        heights = sorted({p[0][3] for p in polygons})
        report("fence_polygons", len(polygons) == expected and inside
               and sum(1 for i in items if i[0] == 5001) == 4,
               {"items": len(items), "polygons": len(polygons), "over_bbox": inside,
                "heights_m": heights[:3] + heights[-3:], "s": round(time.time() - t0, 2)})
        proc.stdin.write("exit\n")
        proc.stdin.close()
    except SystemExit:
        print("\n".join(seen[-30:]), file=sys.stderr)
        raise
    finally:
        if proc.poll() is None:
            proc.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())
