#!/usr/bin/env python3
"""Reduces the public simapp sim-traces to simapp_car_reference.csv (the rows after its header).

Usage: reduce_simapp_traces.py LOGS_DIR > rows.csv, where LOGS_DIR is deepracer-utils'
tests/deepracer/logs at commit 262e3fe37abe8706dc2fa1901e7d046e46b39709 with
sample-droa-solution-logs.tar.gz and sample-continous-action-logs.tar.gz unpacked into
x_sample-droa-solution-logs/ and x_sample-continous-action-logs/. Standard library only.
"""
import collections, csv, glob, math, statistics, sys

L = 0.16397  # wheelbase (m), URDF
root = sys.argv[1].rstrip('/') + '/'
droa = glob.glob(root + 'x_sample-droa-solution-logs/**/*.csv', recursive=True)
cont = glob.glob(root + 'x_sample-continous-action-logs/**/*.csv', recursive=True)


def episodes(files):
    for f in sorted(files):
        eps = collections.OrderedDict()
        for r in csv.DictReader(open(f)):
            eps.setdefault(r['episode'], []).append(r)
        for k, v in eps.items():
            v.sort(key=lambda r: float(r['steps']))
            yield k, v


def steps(v):
    """(distance, tstamp difference) between consecutive rows."""
    return [(math.hypot(float(b['X']) - float(a['X']), float(b['Y']) - float(a['Y'])),
             float(b['tstamp']) - float(a['tstamp'])) for a, b in zip(v, v[1:])]


out = []
# From rest: episode 0 of the evaluation trace (2.5 m/s straight from its second row).
evaluation = [f for f in droa if 'evaluation-simtrace' in f][0]
for k, v in episodes([evaluation]):
    if k == '0':
        s = steps(v)
        for j in range(1, 11):
            out.append(('rest', 0, 2.5, j, round(s[j][0] * 15, 4), round(s[j][0] / s[j][1], 4), 1))
# Speed changes: 1.5 held 3 rows, then 2.5 held 6 rows with |steer| <= 10 deg.
changes = collections.defaultdict(list)
for k, v in episodes(droa + cont):
    c = [round(float(r['throttle']), 2) for r in v]
    st = [abs(float(r['steer'])) for r in v]
    s = steps(v)
    for j in range(4, len(v) - 7):
        if (c[j - 1], c[j]) != (1.5, 2.5) or len(set(c[j - 3:j])) != 1 or len(set(c[j:j + 6])) != 1:
            continue
        if max(st[j:j + 6]) > 10 or any(s[i][0] > 0.5 for i in range(j - 2, j + 6)):
            continue  # a turn, or a reset's jump
        for i in range(-1, 6):
            changes[i].append(s[j + i][0] * 15)
for i, vals in sorted(changes.items()):
    out.append(('change', 1.5, 2.5, i, round(statistics.mean(vals), 4), '', len(vals)))
# Held corners: steer and throttle held 6 rows; curvature = yaw change per metre.
corners = collections.defaultdict(list)
for k, v in episodes(droa + cont):
    for j in range(6, len(v) - 1):
        a, b = v[j], v[j + 1]
        st = [float(v[i]['steer']) for i in range(j - 5, j + 1)]
        th = [float(v[i]['throttle']) for i in range(j - 5, j + 1)]
        if max(st) - min(st) > 0.5 or abs(st[-1]) < 4 or max(th) - min(th) > 0.01:
            continue
        d = math.hypot(float(b['X']) - float(a['X']), float(b['Y']) - float(a['Y']))
        if not 0.02 <= d <= 0.5:
            continue
        dyaw = (float(b['yaw']) - float(a['yaw']) + 180) % 360 - 180
        kappa = math.radians(dyaw) / d * math.copysign(1, st[-1])
        corners[(int(round(abs(st[-1]))), round(th[-1], 2))].append(
            (kappa / (math.tan(math.radians(abs(st[-1]))) / L), d * 15))
for key in sorted(corners):
    x = corners[key]
    if len(x) >= 15:
        out.append(('corner', key[0], key[1], '', round(statistics.median(p[1] for p in x), 4),
                    round(statistics.median(p[0] for p in x), 4), len(x)))
for row in out:
    print(','.join(map(str, row)))
