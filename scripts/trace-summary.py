import csv,math,sys
# Summarises a `csr eval --trace` CSV: per episode the furthest xy from the start, the final
# xy, and over all decisions the share of subgoal offsets with a coordinate on the bound.
path, bound = sys.argv[1], float(sys.argv[2])
rows=list(csv.DictReader(open(path)))
eps={}
for r in rows: eps.setdefault(r['episode'],[]).append(r)
on=n=0
for e,rs in eps.items():
    x0,y0=float(rs[0]['x']),float(rs[0]['y'])
    d=[math.hypot(float(r['x'])-x0,float(r['y'])-y0) for r in rs]
    print(f"episode {e}: {len(rs)} steps, furthest {max(d):.2f} from the start, final xy ({float(rs[-1]['x']):.2f}, {float(rs[-1]['y']):.2f})")
    for r in rs:
        if r['decision']=='1':
            off=[float(r['target_0'])-float(r['z_0']), float(r['target_1'])-float(r['z_1'])]
            n+=1; on+= max(abs(o) for o in off) >= bound*0.999
print(f"decisions {n}, on the bound {on/n:.2f}")
