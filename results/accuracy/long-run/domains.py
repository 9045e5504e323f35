#!/usr/bin/env python3
"""Count c > level domains (periodic 4-neighbour connectivity) in a VTU snapshot; stdlib only."""
import base64, re, struct, sys

def arrays(path):
    txt = open(path).read()
    out = {}
    for m in re.finditer(r'<DataArray[^>]*Name="([^"]+)"[^>]*>([^<]*)</DataArray>', txt):
        name, data = m.group(1), m.group(2).strip()
        raw = base64.b64decode(data)
        n = struct.unpack('<Q', raw[:8])[0]
        if name in ('c', 'Points', 'mu'):
            out[name] = struct.unpack('<%dd' % (n // 8), raw[8:8 + n])
    return out

def count(path, level=0.5):
    a = arrays(path)
    c, p = a['c'], a['Points']
    N = len(c)
    xs = sorted(set(round(p[3*i], 6) for i in range(N)))
    ys = sorted(set(round(p[3*i+1], 6) for i in range(N)))
    nx, ny = len(xs), len(ys)
    ix = {v: k for k, v in enumerate(xs)}; iy = {v: k for k, v in enumerate(ys)}
    grid = [[0]*ny for _ in range(nx)]
    for i in range(N):
        grid[ix[round(p[3*i], 6)]][iy[round(p[3*i+1], 6)]] = c[i]
    res = {}
    for phase, test in (('c>%.2f' % level, lambda v: v > level), ('c<%.2f' % level, lambda v: v <= level)):
        seen = [[False]*ny for _ in range(nx)]
        sizes = []
        for i in range(nx):
            for j in range(ny):
                if seen[i][j] or not test(grid[i][j]): continue
                stack = [(i, j)]; seen[i][j] = True; s = 0
                while stack:
                    a_, b_ = stack.pop(); s += 1
                    for da, db in ((1,0),(-1,0),(0,1),(0,-1)):
                        u, v = (a_+da) % nx, (b_+db) % ny
                        if not seen[u][v] and test(grid[u][v]):
                            seen[u][v] = True; stack.append((u, v))
                sizes.append(s)
        res[phase] = sorted(sizes, reverse=True)
    return res, min(c), max(c), sum(c)/N

for path in sys.argv[1:]:
    res, lo, hi, mean = count(path)
    print(path, ' '.join('%s: %d domains sizes %s' % (k, len(v), v) for k, v in res.items()), 'cmin %.5f cmax %.5f' % (lo, hi))
