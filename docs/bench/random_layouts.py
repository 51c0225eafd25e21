# Random obstacle layouts for the avoidance checks (docs/obstacles.md):
# scenarios/obstacles.toml with its obstacles replaced by 5-9 random shapes
# (cuboids up to 10 m long at any yaw, balls, cylinders, convex prisms), each
# bounding circle at least 2.5 m clear of the target; layout k is seeded 1800 + k.
#
#   python3 docs/bench/random_layouts.py OUT_DIR   # writes OUT_DIR/r1.toml .. r8.toml
#   husky-sim sweep OUT_DIR/r1.toml --seeds 4 --first-seed 301 --set safety.slide_filter=false
import math, os, random, sys
root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
out = sys.argv[1] if len(sys.argv) > 1 else '.'
os.makedirs(out, exist_ok=True)
base = open(os.path.join(root, 'scenarios/obstacles.toml')).read()
head = base[:base.index('[[obstacles]]')]
head = head.replace('../assets', os.path.join(root, 'assets'))
for k in range(1, 9):
    rng = random.Random(1800 + k)
    obs = []
    n = rng.randint(5, 9)
    while len(obs) < n:
        x, y = rng.uniform(-16, 16), rng.uniform(-16, 16)
        kind = rng.choice(['cuboid', 'cuboid', 'ball', 'cylinder', 'prism'])
        if kind == 'cuboid':
            hx, hy = rng.uniform(0.5, 5.0), rng.uniform(0.3, 1.0)
            r = math.hypot(hx, hy)
            txt = f'shape = "cuboid"\nhalf_extents_m = [{hx:.2f}, {hy:.2f}, 0.5]\nposition_m = [{x:.2f}, {y:.2f}, 0.5]\nyaw_rad = {rng.uniform(-3.1, 3.1):.2f}\n'
        elif kind == 'ball':
            r = rng.uniform(0.5, 2.0)
            txt = f'shape = "ball"\nradius_m = {r:.2f}\nposition_m = [{x:.2f}, {y:.2f}, {r:.2f}]\n'
        elif kind == 'cylinder':
            r = rng.uniform(0.5, 2.5)
            txt = f'shape = "cylinder"\nradius_m = {r:.2f}\nhalf_height_m = 1.0\nposition_m = [{x:.2f}, {y:.2f}, 1.0]\n'
        else:
            m = rng.randint(3, 6); rr = rng.uniform(1.0, 3.0)
            pts = sorted(rng.uniform(0, 2 * math.pi) for _ in range(m))
            P = ', '.join(f'[{rr*math.cos(a):.2f}, {rr*math.sin(a):.2f}]' for a in pts)
            r = rr
            txt = f'shape = "prism"\npoints_m = [{P}]\nhalf_height_m = 0.5\nposition_m = [{x:.2f}, {y:.2f}, 0.5]\n'
        if math.hypot(x, y) - r < 2.5:
            continue
        obs.append(txt)
    s = head + ''.join(f'[[obstacles]]\nname = "o{i}"\n{t}\n' for i, t in enumerate(obs))
    s = s.replace('name = "obstacles"', f'name = "rand{k}"', 1)
    open(os.path.join(out, f'r{k}.toml'), 'w').write(s)
