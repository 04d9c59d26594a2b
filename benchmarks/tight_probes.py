#!/usr/bin/env python3
"""Probes drawn from a solution, to score other solutions against it.

    radiosity solve room-10k --link-tolerance 4e-4 --seed 7 -o tight.ply
    python3 benchmarks/tight_probes.py tight.ply tight_probes.json [--count 3000] [--seed 1]
    radiosity evaluate tight_probes.json candidate.ply      # rms_over_mean

Reads a binary PLY written by `radiosity solve` (per-vertex float x y z, nx ny nz,
radiosity_r/g/b, uchar red green blue; faces as vertex lists) and writes `--count` probes
drawn uniformly by area over its faces, each with the radiosity interpolated there. PLY
exports carry no emission, so faces all of whose vertices are brighter than 8 times the
median vertex (the light panels) are left out. Standard library only.
"""
import argparse
import bisect
import itertools
import json
import random
import struct

VERTEX = struct.Struct("<9f3B")


def load(path):
    data = open(path, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    vertices = int(header.split("element vertex ")[1].split()[0])
    faces = int(header.split("element face ")[1].split()[0])
    if VERTEX.size * vertices > len(data) - end:
        raise SystemExit(f"{path}: not a binary PLY of this layout")
    v = [VERTEX.unpack_from(data, end + k * VERTEX.size) for k in range(vertices)]
    at, triangles = end + vertices * VERTEX.size, []
    for _ in range(faces):
        count = data[at]
        ids = struct.unpack_from(f"<{count}i", data, at + 1)
        at += 1 + 4 * count
        triangles += [(ids[0], ids[k], ids[k + 1]) for k in range(1, count - 1)]
    return v, triangles


def sub(a, b):
    return [a[i] - b[i] for i in range(3)]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("solution")
    parser.add_argument("out")
    parser.add_argument("--count", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    v, triangles = load(args.solution)
    brightness = sorted(sum(p[6:9]) for p in v)
    median = brightness[len(brightness) // 2]
    areas = []
    for t in triangles:
        a, b, c = (v[k] for k in t)
        n = cross(sub(b[:3], a[:3]), sub(c[:3], a[:3]))
        lit = min(sum(v[k][6:9]) for k in t) > 8 * median
        areas.append(0.0 if lit else 0.5 * sum(x * x for x in n) ** 0.5)
    running = list(itertools.accumulate(areas))
    rng = random.Random(args.seed)
    probes = []
    while len(probes) < args.count:
        t = triangles[bisect.bisect_right(running, rng.random() * running[-1])]
        s, r = rng.random(), rng.random()
        if s + r > 1:
            s, r = 1 - s, 1 - r
        w = [1 - s - r, s, r]
        p = [v[k] for k in t]
        n = cross(sub(p[1][:3], p[0][:3]), sub(p[2][:3], p[0][:3]))
        length = sum(x * x for x in n) ** 0.5
        probes.append({
            "surface": "surface",
            "position": [sum(w[q] * p[q][i] for q in range(3)) for i in range(3)],
            "normal": [x / length for x in n],
            "B": [sum(w[q] * p[q][6 + i] for q in range(3)) for i in range(3)],
        })
    json.dump({"probes": probes}, open(args.out, "w"))
    print(f"{len(probes)} probes from {len(triangles)} triangles")


if __name__ == "__main__":
    main()
