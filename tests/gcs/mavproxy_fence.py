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

import sys
import time

from peer_steps import MavProxy, report

# A fence of a thousand items, each asked for and answered in turn.
TIMEOUT_S = 60.0
# A listed item: its command, latitude, longitude, z and param1 (not its frame).
ITEM = r"^(500[124]) \d+ ([-\d.]+) ([-\d.]+) ([-\d.]+) p1=([-\d.]+)"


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
    mp = MavProxy(addr, workdir, "fence", TIMEOUT_S)
    expect = mp.expect

    with mp.session():
        report("connect", expect(r"Detected vehicle 1:1", 10.0) is not None)
        mp.send("fence list")
        t0 = time.time()
        # The listing is printed once the whole fence has arrived.
        items = []
        first = expect(ITEM, TIMEOUT_S)
        if first:
            items.append([float(g) for g in first.groups()])
            while True:
                m = expect(ITEM, 2.0)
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
        mp.exit()
    return 0


if __name__ == "__main__":
    sys.exit(main())
