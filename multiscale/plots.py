"""Figures (PNG, matplotlib's Agg backend). Stresses are plotted compression-positive, as the axes say."""
import csv

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_csv(path):
    """A CSV with a header row -> dict of float arrays."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], rows[1:]
    data = np.array([[float(x) for x in r] for r in body]) if body else np.zeros((0, len(head)))
    return {h: data[:, i] for i, h in enumerate(head)}


def plot_element_test(csv_path, png_path):
    d = read_csv(csv_path)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.plot(100 * d["axial_strain"], -d["axial_stress"] / 1e3, label="axial")
    a1.plot(100 * d["axial_strain"], -d["lateral_stress"] / 1e3, label="lateral")
    a1.set_xlabel("axial strain (%)")
    a1.set_ylabel("stress (kPa, compression positive)")
    a1.legend()
    a1.grid(alpha=0.3)
    a2.plot(100 * d["axial_strain"], -100 * d["volumetric_strain"])
    a2.set_xlabel("axial strain (%)")
    a2.set_ylabel("volumetric strain (%, compression positive)")
    a2.grid(alpha=0.3)
    fig.suptitle("Pure-DEM drained biaxial test of one RVE")
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return png_path
