"""Uniaxial compression of soft hydrogel spheres: Hertz against multi-contact.

What it shows: the paper's calibration scene built from the library (not the CLI) — a
514-sphere hydrogel packing (the measured one, downloaded into the data cache on first use;
``--quick``: a generated one of 120 spheres of the same statistics) in the rigid container,
compressed by the piston with pairwise Hertz, standard multi-contact (Brodu 2015), the
calibrated advanced multi-contact model (Ghods 2022) and the calibrated patch closure that
``mcdem.calibrated`` returns (the set-up a user starts from). Multi-contact stiffens the
dense packing: the piston stress at phi = 0.70 is several times the pairwise one. Writes
``hydrogel_compression.png``.

    python examples/hydrogel_compression.py            # ~1 min on one core
    python examples/hydrogel_compression.py --quick    # generated packing, no download

Offline without the data: ``mcdem data fetch hydrogel514`` says how to place the file by hand.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import mcdem
from mcdem._plot import pyplot, save_figure
from mcdem.engine.timestep import hertz_dt
from mcdem.scenes import hydrogel514
from mcdem.scenes.compression import compression_scene, uniaxial_compression
from mcdem.scenes.packing import box_packing


def packing(quick: bool):
    if not quick:
        x, r, _ = hydrogel514.load()  # the dataset, fetched on first use
        return x, r, hydrogel514.PISTON_START, "measured hydrogel514"
    n = 120 if quick else 514
    pk = box_packing(
        n,
        0.587,
        hydrogel514.BOX_XY if not quick else (0.1, 0.1),
        hydrogel514.MEAN_DIAMETER,
        hydrogel514.STD_DIAMETER,
        seed=1,
    )
    return pk.positions, pk.radii, float(pk.upper[2]), f"generated, N = {n}"


def main(quick: bool = False, out: Path = Path(".")) -> dict:
    x, r, h0, label = packing(quick)
    lxy = hydrogel514.BOX_XY if not quick or label.startswith("measured") else (0.1, 0.1)
    nu = hydrogel514.POISSON_RATIO
    models = {
        "Hertz": (mcdem.ContactModel(restitution=0.3), 1.0),
        "standard MC": (
            mcdem.ContactModel(restitution=0.3, multicontact=mcdem.MultiContact()),
            1.0,
        ),
    }
    mc, e_scale = mcdem.calibrated_multicontact(nu, closure="advanced")
    models["calibrated advanced MC"] = (
        mcdem.ContactModel(restitution=0.3, multicontact=mc),
        e_scale,
    )
    # the calibrated set-up in one call: the material with E scaled and the contact model
    gel = mcdem.Material(hydrogel514.YOUNGS_MODULUS, nu, hydrogel514.DENSITY)
    mat, model = mcdem.calibrated(gel, restitution=0.3)
    models["calibrated patch MC"] = (model, mat.youngs_modulus / gel.youngs_modulus)
    curves = {}
    for name, (model, scale) in models.items():
        mat = mcdem.Material(hydrogel514.YOUNGS_MODULUS * scale, nu, hydrogel514.DENSITY)
        dt = hertz_dt(float(np.min(r)), mat.density, mcdem.Material(hydrogel514.YOUNGS_MODULUS, nu))
        scene = compression_scene(x, r, lxy, h0, mat, model, dt)
        res = uniaxial_compression(
            scene,
            end_phi=0.66 if quick else 0.70,
            speed=0.008 if quick else 0.004,
            samples=10 if quick else 30,
            settle_steps=500,
            on_failure="truncate",
            model_name=name,
        )
        curves[name] = res
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for name, res in curves.items():
        ax.plot(res.phi, res.stress, label=name)
    ax.set_xlabel(r"solid fraction $\phi$")
    ax.set_ylabel(r"piston stress $\sigma_{zz}$ [Pa]")
    ax.set_title(f"hydrogel compression ({label})", fontsize=9)
    ax.legend()
    save_figure(fig, Path(out) / "hydrogel_compression.png")
    end = {name: float(res.stress[-1]) for name, res in curves.items()}
    for name, s in end.items():
        print(f"{name:24s} sigma_zz at phi = {curves[name].phi[-1]:.3f}: {s:8.2f} Pa")
    return {"stress_end": end, "mc_over_hertz": end["standard MC"] / end["Hertz"]}


if __name__ == "__main__":
    try:
        main(quick="--quick" in sys.argv)
    except mcdem.InputError as exc:  # e.g. the dataset cannot be downloaded
        sys.exit(f"hydrogel_compression.py: {exc}")
