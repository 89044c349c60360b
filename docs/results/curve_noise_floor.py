#!/usr/bin/env python3
"""How far a mean success curve falls below its start by evaluation noise alone.

A policy that never changes, with success probability p_k on seed k, is
evaluated at a start point and at `points` later points, each point `episodes`
episodes per seed; the mean curve averages the seeds. Prints, over `trials`
simulated curves, the chance that the lowest later point is more than 10
points below the start, and the median fall.

    python3 docs/results/curve_noise_floor.py 0.88,0.82,0.68,0.90 10 17
"""
import random
import sys


def simulate(ps, episodes, points, trials=20000, seed=1):
    rng = random.Random(seed)

    def point():
        return sum(sum(rng.random() < p for _ in range(episodes)) for p in ps) / (episodes * len(ps))

    falls = sorted(point() - min(point() for _ in range(points)) for _ in range(trials))
    return sum(f > 0.10 for f in falls) / trials, falls[trials // 2]


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit("usage: curve_noise_floor.py p0,p1,... episodes points")
    ps = [float(x) for x in sys.argv[1].split(",")]
    if not ps or any(not 0 <= p <= 1 for p in ps):
        sys.exit("success probabilities must be in [0, 1]")
    episodes, points = int(sys.argv[2]), int(sys.argv[3])
    if episodes < 1 or points < 1:
        sys.exit("episodes and points must be >= 1")
    trials = 20000 if episodes * len(ps) <= 100 else 4000
    chance, median = simulate(ps, episodes, points, trials)
    print(f"success {ps}, {episodes} episodes per point, {points} points after the start: "
          f"P(fall > 10 points) = {chance:.2f}, median fall {100 * median:.1f} points ({trials} trials)")
