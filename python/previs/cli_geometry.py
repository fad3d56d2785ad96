"""``previs atomize``: fill a mesh file with atoms once and keep the part (see docs/geometry.md).

``previs atomize MESH --out PART.npz`` writes the atoms and bonds of the filled mesh; a scene loads
it with ``shape = "atoms"``, ``file = "PART.npz"`` and does not atomize the mesh again.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from . import geometry as G
from . import scene as S
from .errors import SceneError


def register(sub: argparse._SubParsersAction) -> None:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--traceback", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    p = sub.add_parser("atomize", parents=[common], help="fill a mesh file with atoms and save the part")
    p.add_argument("mesh", help="STL, OBJ, PLY, glTF/GLB, ... file")
    p.add_argument("--out", required=True, help="the part file to write (.npz)")
    p.add_argument("--spacing", type=float, default=1.0, help="lattice spacing in atom radii (default 1)")
    p.add_argument("--scale", type=float, default=1.0, help="atom radii per mesh unit (default 1)")
    p.add_argument("--fill", choices=G.FILLS, default="solid", help="solid (default) or shell")
    p.add_argument("--force", action="store_true", help="write over an existing part file")
    p.set_defaults(func=cmd_atomize)


def cmd_atomize(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.suffix != ".npz":
        raise SceneError(f"--out {args.out}: a part file ends in .npz")
    if Path(args.mesh).resolve() == out.resolve():
        raise SceneError(f"--out {args.out} is the mesh itself: name another file")
    if out.exists() and not args.force:
        raise SceneError(f"{args.out} exists: give --force to write over it, or name another file")
    t0 = time.perf_counter()
    f = G.cached_mesh_fill(args.mesh, args.scale, args.spacing, args.fill, where=f"mesh {args.mesh}")
    bonds = S.pairs_within(f.positions, 1.75 * f.spacing)
    secs = time.perf_counter() - t0
    G.save_part(out, f.positions, bonds, source=str(args.mesh), fill=f.fill, spacing=f.spacing,
                volume=f.volume, atoms_volume=f.atoms_volume, scale=args.scale)  # fmt: skip
    vol = f"; atoms' volume {f.volume_error:+.2%} of the mesh's" if f.fill == "solid" else " (a shell)"
    what = f"{len(f.positions)} atoms, {len(bonds)} bonds, {f.fill} at spacing {f.spacing:g}"
    print(f"{out}: {what}{vol}; {secs:.2f} s")
    return 0
