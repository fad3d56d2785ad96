"""How long a mesh takes to become atoms, and the memory it takes (issue: 10^5 triangles to about
10^5 atoms in at most 5 s; 10^6 atoms in at most 60 s and under 4 GiB).

    python bench/atomize.py            # both cases, each in a fresh process: seconds, peak RSS

Each case writes a mesh of about 10^5 triangles (a torus: not aligned with the lattice) to an
STL file, then times what ``shape = "mesh"`` does with it: read the file, scale it, fill it solid,
and find the 26-neighbour bonds (``previs atomize`` does the same and saves the part).
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CASES = {"1e5 atoms": 1.62, "1e6 atoms": 3.49}  # scale giving about that many atoms at spacing 1


def one(stl: str, scale: float) -> dict:
    from previs import geometry as G
    from previs import scene as S

    t0 = time.perf_counter()
    mesh = G.load_mesh(stl)
    t1 = time.perf_counter()
    mesh.apply_scale(scale)
    f = G.fill_mesh(mesh, 1.0)
    t2 = time.perf_counter()
    bonds = S.pairs_within(f.positions, 1.75)
    t3 = time.perf_counter()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB -> GiB
    return {"triangles": len(mesh.faces), "atoms": len(f.positions), "bonds": len(bonds), "read_s": t1 - t0,
            "fill_s": t2 - t1, "bonds_s": t3 - t2, "total_s": t3 - t0, "volume_error": f.volume_error,
            "peak_rss_gib": rss}  # fmt: skip


def main() -> None:
    if len(sys.argv) == 3:
        print(json.dumps(one(sys.argv[1], float(sys.argv[2]))))
        return
    import trimesh

    with tempfile.TemporaryDirectory() as d:
        stl = str(Path(d) / "torus.stl")
        m = trimesh.creation.torus(
            major_radius=20.0, minor_radius=8.0, major_sections=400, minor_sections=128
        )
        m.apply_transform(trimesh.transformations.rotation_matrix(0.3, [1, 1, 0]))
        m.export(stl)
        print(f"{'case':<10} {'triangles':>9} {'atoms':>9} {'bonds':>10} {'read s':>7} {'fill s':>7} "
              f"{'bonds s':>7} {'total s':>7} {'volume':>8} {'peak GiB':>8}")  # fmt: skip
        for name, scale in CASES.items():
            out = subprocess.run([sys.executable, __file__, stl, str(scale)], capture_output=True, text=True)
            if out.returncode:
                print(f"{name}: failed\n{out.stderr}")
                continue
            r = json.loads(out.stdout)
            print(f"{name:<10} {r['triangles']:>9} {r['atoms']:>9} {r['bonds']:>10} {r['read_s']:>7.2f} "
                  f"{r['fill_s']:>7.2f} {r['bonds_s']:>7.2f} {r['total_s']:>7.2f} {r['volume_error']:>+8.2%} "
                  f"{r['peak_rss_gib']:>8.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
