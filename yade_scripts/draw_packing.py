"""Draw a packing (disks coloured by rotation, contact forces as lines) to a PNG.

    python -m yade_scripts.draw_packing PACKING.yade.bin OUT.png [--title TEXT]
"""
import argparse
import sys

import numpy as np

from yade_scripts import dem
from yade_scripts.dem import O


def draw(packing, png, title=""):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import Circle

    O.load(packing)
    h = O.cell.hSize
    disks, rot = [], []
    for b in O.bodies:
        p = O.cell.wrap(b.state.pos)
        disks.append(Circle((p[0] * 1e3, p[1] * 1e3), b.shape.radius * 1e3))
        q = b.state.ori * b.state.refOri.conjugate()
        axis, angle = q.toAxisAngle()
        rot.append(np.degrees(angle) * (1 if axis[2] >= 0 else -1))
    segs, forces = [], []
    for i in O.interactions:
        if not i.isReal:
            continue
        a = O.cell.wrap(O.bodies[i.id1].state.pos)
        d = O.bodies[i.id2].state.pos + h * dem.Vector3(*i.cellDist) - O.bodies[i.id1].state.pos
        segs.append([(a[0] * 1e3, a[1] * 1e3), ((a[0] + d[0]) * 1e3, (a[1] + d[1]) * 1e3)])
        forces.append(i.phys.normalForce.norm())
    fig, ax = plt.subplots(figsize=(6, 6))
    pc = PatchCollection(disks, array=np.array(rot), cmap="coolwarm", edgecolor="k", linewidth=0.2)
    lim = max(abs(min(rot)), abs(max(rot)), 1e-6)
    pc.set_clim(-lim, lim)
    ax.add_collection(pc)
    f = np.array(forces)
    ax.add_collection(LineCollection(segs, linewidths=0.3 + 3.0 * f / max(f.max(), 1e-30), colors="k"))
    ax.set_xlim(0, h[0, 0] * 1e3)
    ax.set_ylim(0, h[1, 1] * 1e3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(title or packing, fontsize=9)
    fig.colorbar(pc, ax=ax, label="particle rotation (deg)", shrink=0.8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("packing")
    ap.add_argument("png")
    ap.add_argument("--title", default="")
    a = ap.parse_args(argv)
    draw(a.packing, a.png, a.title)
    return 0


if __name__ == "__main__":
    sys.exit(main())
