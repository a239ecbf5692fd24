#!/usr/bin/env python3
"""Reference moments of the task density over convex cells, for swarm's slab test
(swarm/tests/centroid_reference.csv): polygons of every kind a swarm run makes (through
the peak, beside it, metres away; centimetres to metres across; rotated, elongated
Gaussians; 24 cells, about 10 minutes), integrated in the plane's own coordinates with 20-digit arithmetic (mpmath):
for each x the y-integral in closed form (the exponent is quadratic in y), the x-integral
by mpmath's tanh-sinh quadrature between the vertices. Independent of the slab method's
whitening, frame and panels.

    pip install mpmath && python3 scripts/centroid_reference.py > swarm/tests/centroid_reference.csv
"""
import math
import random

import mpmath as mp

mp.mp.dps = 20


def gaussian_b(sx, sy, th):
    s, c, s2 = mp.sin(th), mp.cos(th), mp.sin(2 * th)
    sx2, sy2 = 2 * sx * sx, 2 * sy * sy
    return c * c / sx2 + s * s / sy2, s2 / (2 * sx2) - s2 / (2 * sy2), s * s / sx2 + c * c / sy2


def reference(poly, center, sx, sy, th, pieces):
    a, b, c = gaussian_b(mp.mpf(sx), mp.mpf(sy), mp.mpf(th))
    cx, cy = mp.mpf(center[0]), mp.mpf(center[1])
    pts = [(mp.mpf(x), mp.mpf(y)) for x, y in poly]
    n = len(pts)

    def bounds(x):
        ys = []
        for i in range(n):
            (x0, y0), (x1, y1) = pts[i], pts[(i + 1) % n]
            if x0 != x1 and (x0 - x) * (x1 - x) <= 0:
                ys.append(y0 + (y1 - y0) * (x - x0) / (x1 - x0))
        return min(ys), max(ys)

    def inner(x, k):
        lo, hi = bounds(x)
        dx = x - cx
        sh = b * dx / c  # exponent = c (dy + sh)² + (a − b²/c) dx²
        ta, tb = (lo - cy + sh) * mp.sqrt(c), (hi - cy + sh) * mp.sqrt(c)
        base = mp.exp(-(a - b * b / c) * dx * dx)
        if ta > 0:
            diff = mp.erfc(ta) - mp.erfc(tb)
        elif tb < 0:
            diff = mp.erfc(-tb) - mp.erfc(-ta)
        else:
            diff = mp.erf(tb) - mp.erf(ta)
        m0 = base * diff * mp.sqrt(mp.pi) / 2 / mp.sqrt(c)
        if k == 0:
            return m0
        if k == 1:
            return m0 * x
        t1 = base * (mp.exp(-ta * ta) - mp.exp(-tb * tb)) / (2 * c)
        return t1 - sh * m0 + cy * m0

    xs = sorted(set(p[0] for p in pts))
    # Between the vertices, `pieces` pieces each (a far cell's weight is a thin layer).
    grid = [xs[i] + (xs[i + 1] - xs[i]) * j / pieces for i in range(len(xs) - 1) for j in range(pieces)] + [xs[-1]]
    m = [mp.quad(lambda x: inner(x, k), grid) for k in range(3)]
    return m[0], m[1] / m[0], m[2] / m[0]


def main():
    rng = random.Random(7)
    print("case,sigma_x,sigma_y,theta,center_x,center_y,log_mass,centroid_x,centroid_y,polygon")
    case = 0
    for dist in [0.0, 0.1, 0.3, 0.6, 1.5, 4.0]:
        for size in [0.05, 0.3, 1.0, 3.0]:
            sx, sy, th = 0.03 + 0.3 * rng.random(), 0.03 + 0.3 * rng.random(), 2 * math.pi * rng.random()
            center = (rng.random() - 0.5, rng.random() - 0.5)
            at = 2 * math.pi * rng.random()
            c = (center[0] + dist * mp.cos(at), center[1] + dist * mp.sin(at))
            angles = sorted(2 * math.pi * rng.random() for _ in range(3 + case % 7))
            rx, ry, rot = size * (0.3 + rng.random()), size * (0.3 + rng.random()), rng.random()
            poly = []
            for a in angles:
                x, y = rx * mp.cos(a), ry * mp.sin(a)
                poly.append((float(c[0] + x * mp.cos(rot) - y * mp.sin(rot)), float(c[1] + x * mp.sin(rot) + y * mp.cos(rot))))
            # 40 pieces between vertices resolve a cell near the peak; a far one (mass
            # below e^-10) gets 400 (with 40, a cell at exponent 769 was 3e-5 off; with 400
            # the mass of one at exponent 780 is 2e-9 off, with 1200 2e-11).
            m0, gx, gy = reference(poly, center, sx, sy, th, 40)
            if m0 < mp.exp(-10):
                m0, gx, gy = reference(poly, center, sx, sy, th, 400)
            verts = " ".join(f"{x!r}:{y!r}" for x, y in poly)
            print(f"{case},{sx!r},{sy!r},{th!r},{center[0]!r},{center[1]!r},{mp.nstr(mp.log(m0), 20)},"
                  f"{mp.nstr(gx, 20)},{mp.nstr(gy, 20)},{verts}")
            case += 1


if __name__ == "__main__":
    main()
