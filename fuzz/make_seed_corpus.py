#!/usr/bin/env python3
"""Writes the seed corpus of the fuzz targets (fuzz/corpus/<target>/seed_*) from the test logs in
data/test and hand-written edge cases. Crashers found by the fuzzers are committed beside the
seeds as crash_* / timeout_* (never rewritten by this script). Run from the repository root:
  python3 fuzz/make_seed_corpus.py"""
import gzip
import os
import struct

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORPUS = os.path.join(ROOT, "fuzz", "corpus")


def write(target, name, data):
    os.makedirs(os.path.join(CORPUS, target), exist_ok=True)
    if isinstance(data, str):
        data = data.encode("latin-1")
    with open(os.path.join(CORPUS, target, "seed_" + name), "wb") as f:
        f.write(data)


def gz(data):
    # mtime 0: the same bytes on every run
    return gzip.compress(data.encode("latin-1") if isinstance(data, str) else data, mtime=0)


def log_lines(path, count, prefix=None):
    out = []
    with gzip.open(os.path.join(ROOT, path), "rt", encoding="latin-1") as f:
        for line in f:
            if prefix is None or line.startswith(prefix):
                out.append(line)
                if len(out) == count:
                    break
    return out


# --- CARMEN ----------------------------------------------------------------------------------
head = log_lines("data/test/aces_700.clf.gz", 14)  # comments, PARAMs, first ODOM / FLASER lines
flaser = log_lines("data/test/intel_head.clf.gz", 1, "FLASER ")[0]
odom = log_lines("data/test/intel_head.clf.gz", 2, "ODOM ")
write("carmen", "aces_head.clf", "".join(head))
write("carmen", "intel_lines.clf", odom[0] + flaser + odom[1])
write("carmen", "intel_lines.clf.gz", gz(odom[0] + flaser + odom[1]))
write("carmen", "crlf.clf", (odom[0] + odom[1]).replace("\n", "\r\n"))
write("carmen", "robotlaser.log",
      "# a hand-written ROBOTLASER1 log\n"
      "ROBOTLASER1 0 -1.0 2.0 0.5 8.0 0.01 0 5 1.0 2.0 8.0 3.5 4.25 2 0.5 0.7 "
      "1.0 2.3 1.5707963267948966 1.0 2.0 1.5707963267948966 0.1 0.0 0.5 0.2 0.0 "
      "1234.5 host 0.1\n"
      "ROBOTLASER2 0 -1.0 2.0 0.5 8.0 0.01 0 1 1.0 0 0 0 0 0 0 0 0 0 0 0 0 1235.0 host 0.2\n")
write("carmen", "params.clf",
      "PARAM laser_front_laser_fov 180 host 0\n"
      "PARAM laser_front_laser_resolution 1.0 host 0\n"
      "PARAM robot_frontlaser_offset 0.2 host 0\n"
      "PARAM laser_rear_laser_max_range 8.0 host 0\n"
      "FLASER 3 1.0 2.0 8.0 0 0 0 0 0 0 5.0 host 5.1\n"
      "RLASER 4 1.0 8.0 8.0 8.0 1 2 3 1 2 3 6.0 host 6.1\n"
      "SYNC x\nTRUEPOS 1 2 3\nNEFF 3\nUNKNOWN_MESSAGE 1 2\n\n")
write("carmen", "edge_numbers.clf",
      "ODOM 1e308 -1e308 3.141592653589793 0 0 0 1 h 1\n"
      "ODOM +1 -0 -3.1415926535897936 nan 0 0 2 h 2\n"
      "FLASER 5 1e39 1e39 1e39 1e39 1e39 0 0 0 0 0 0 3 h 3\n"
      "FLASER 1 -0.0 1 2 3 1 2 3 4 h 4\n")
write("carmen", "nul_byte.clf", odom[0].rstrip("\n") + "\0junk\n" + odom[1])
write("carmen", "truncated.clf.gz", gz(odom[0] + flaser)[:-9])
write("carmen", "two_members.clf.gz", gz(odom[0]) + gz(odom[1]) + b"trailing garbage")

# --- pose graphs ------------------------------------------------------------------------------
g2o = ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1.03039 0.0113498 -0.0129577\n"
       "EDGE_SE2 0 1 1.03039 0.0113498 -0.0129577 44.7214 0 0 44.7214 0 44.7214\n"
       "EDGE_SE2 1 2 1.0139 -0.0586393 -0.013225 44.7214 0 0 44.7214 0 44.7214\n"
       "FIX 0\n# comment\n\n")
write("g2o", "g2o.g2o", g2o)
write("g2o", "g2o.g2o.gz", gz(g2o))
write("g2o", "toro.graph",
      "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\n"
      "EDGE2 0 1 1 0 0 100 0 100 1000 0 0\nEDGE2 1 0 -1 0 0.1 50 1 60 400 2 3\n")
write("g2o", "isam.txt",
      "ODOMETRY 0 1 1.03039 0.0113498 -0.0129577 44.72135955 0 0 44.72135955 0 44.72135955\n"
      "EDGE2 0 2 2.0 0 0 44.72135955 0 0 44.72135955 0 44.72135955\n")
write("g2o", "isam_groundtruth.txt", "EDGE2 0 1 1 0 0 10 1 2 10 3 10\nEDGE2 1 2 1 0 0 10 -5 0 1 0 1\n")
write("g2o", "edge_cases.g2o",
      "VERTEX_SE2 0 1e308 -1e308 -3.1415926535897936\n"
      "EDGE_SE2 0 1 0 0 3.141592653589793 1 0 0 1 0 1\n"
      "EDGE_SE2 1 1 0 0 0 1 0 0 1 0 1\n"
      "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n")

# --- relations --------------------------------------------------------------------------------
with open(os.path.join(ROOT, "data/test/aces_700.relations"), encoding="latin-1") as f:
    rel = "".join(f.readlines()[:6])
write("relations", "aces.relations", rel)
write("relations", "aces.relations.gz", gz(rel))
write("relations", "gap_edges.relations",
      "# t1 t2 x y z roll pitch yaw\n"
      "0 2.000000 1 0 0 0 0 0.1\n10 20 0 1 0 0 0 -0.1\n100 160 0 0 0 0 0 3.141592653589793\n"
      "1e6 -1e6 1e6 -1e6 0 0 0 1\n")
write("relations", "huge.relations", "1e308 -1e308 1e308 1e308 0 0 0 1e308\n")
write("relations", "bad.relations", "1 2 3 4 5 6 7\n1 2 3 4 5 6 7 nan\n")

# Numbers at the edges of the readers' ranges (core/text_fields.h) and just beyond (issue 27).
write("carmen", "ranges.clf",
      'PARAM robot_frontlaser_offset -1e308 nohost 0\n'
      'PARAM robot_rearlaser_offset 10 nohost 0\n'
      'PARAM laser_front_laser_fov 720 h 0\n'
      'PARAM robot_front_laser_max 1e4 h 0\n'
      'FLASER 3 0 10000 3.4 1e6 -1e6 1e6 -1e6 1e6 -1e6 1e10 h -1e10\n'
      'FLASER 3 1 1 1 0 0 0 1000000.0000001 0 0 5 h 5\n'
      'FLASER 3 1 10000.001 1 0 0 0 0 0 0 5 h 5\n'
      'ODOM 1e6 -1e6 -1e6 1e9 -1e9 1e9 -1e10 h 1e10\n'
      'ODOM 0 0 1e300 0 0 0 1 h 1\n'
      'RLASER 3 1 1 1 0 0 0 0 0 0 1e11 h 1\n'
      'ROBOTLASER1 0 -1.5 3.14 0.0175 1e4 0.01 0 1 1.0 1 1e9 '
      '1e6 -1e6 1e6 -1e6 1e6 -1e6 0 0 0 0 0 1 h 0\n'
      'ROBOTLASER2 0 -100 2.0 0.5 8.0 0.01 0 1 1.0 0 0 0 0 0 0 0 0 0 0 0 0 1 h 0\n')
write("g2o", "ranges_edge.g2o",
      'VERTEX_SE2 0 1e6 -1e6 0.5\n'
      'VERTEX_SE2 1 -1e6 1e6 -1e6\n'
      'EDGE_SE2 0 1 -1e6 1e6 1e6 1e12 0 0 1e12 0 1e12\n')
write("g2o", "ranges_beyond.g2o",
      'EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n'
      'EDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n'
      'EDGE_SE2 0 2 1.7976931348623157e308 0 0 1 0 0 1 0 1\n'
      'EDGE_SE2 0 1 1e308 1e308 1e308 1 0 0 1 0 1\n')
write("g2o", "ranges_isam.txt", 'ODOMETRY 0 1 1 0 0 1e6 0 0 1 0 1\nEDGE2 1 2 1 0 0 1e7 0 0 1 0 1\n')
write("relations", "ranges.relations", '1e10 -1e10 1e6 -1e6 1e6 1e6 -1e6 1e6\n0 1 1e7 0 0 0 0 0\n')

# --- submaps (adit.v1.UploadSubmapsRequest wire bytes; first byte 0 = raw, 1 = structured) ----
def varint(v):
    v &= (1 << 64) - 1
    out = b""
    while True:
        b = v & 0x7F
        v >>= 7
        if v:
            out += bytes([b | 0x80])
        else:
            return out + bytes([b])


def key(field, wire):
    return varint((field << 3) | wire)


def ld(field, payload):
    return key(field, 2) + varint(len(payload)) + payload


def dbl(field, v):
    return key(field, 1) + struct.pack("<d", v)


def vint(field, v):
    return key(field, 0) + varint(v)


def pose(x, y, th):
    return dbl(1, x) + dbl(2, y) + dbl(3, th)


def submap(robot="robot_a", index=0, w=4, h=3, res=0.05, ox=-0.1, oy=-0.05, cells=None,
           points=(0.1, 0.0, 0.0, 0.05), poses=((1.0, (0, 0, 0)),), prev=(0.5, 0, 0.1),
           cov=(0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.001), local=(0.5, 0, 0.1)):
    geometry = dbl(1, res) + dbl(2, ox) + dbl(3, oy) + vint(4, w) + vint(5, h)
    if cells is None:
        cells = bytes((i * 37) % 256 for i in range(w * h))
    grid = ld(1, geometry) + ld(2, cells)
    s = ld(1, robot.encode()) + vint(2, index) + dbl(3, 1.0) + dbl(4, 2.0) + ld(5, grid)
    s += ld(6, b"".join(struct.pack("<f", p) for p in points))
    for t, p in poses:
        s += ld(7, dbl(1, t) + ld(2, pose(*p)))
    s += ld(8, pose(*prev)) + ld(9, b"".join(struct.pack("<d", c) for c in cov)) + ld(10, pose(*local))
    return ld(1, s)


write("submap", "valid.pb", b"\0" + submap())
write("submap", "valid_index1.pb", b"\0" + submap(index=1, robot="r2-d2.x_", w=16, h=16))
write("submap", "at_bounds.pb", b"\0" + submap(ox=-1000, oy=999.0, w=20, h=20, res=0.05,
                                            prev=(1e6, -1e6, 3.141592653589793)))
write("submap", "far_origin.pb", b"\0" + submap(ox=1e12))
write("submap", "step_1e300.pb", b"\0" + submap(prev=(1e300, 0, 0)))
write("submap", "cells_mismatch.pb", b"\0" + submap(cells=b"\1\2\3"))
write("submap", "negative_size.pb", b"\0" + submap(w=-1, h=-2147483648, cells=b"\0" * 8))
write("submap", "not_protobuf.pb", b"\0\xff\xfe\xfd garbage")
write("submap", "structured_a", bytes([1]) + bytes(range(0, 256, 3)))
write("submap", "structured_b", bytes([3]) + bytes((i * 91) % 256 for i in range(300)))
