"""Dense simple shear with Lees–Edwards boundaries: protocol, observables, error bars.

One run (:func:`run_shear`) shears a cubic periodic packing of soft spheres at a constant
rate and returns time-averaged rheology with autocorrelation-aware error bars.

Units and dimensionless groups
------------------------------
Runs are made in reduced units: particle diameter d = 1, particle density rho = 1 and
stiffness scale k = 1. The stiffness scale is

* Hertz (and the multi-contact models built on it): k = E d, with E the particles' Young's
  modulus (so the material has E = k / d);
* Hooke: k = the spring constant.

Every reported quantity is then already dimensionless, but the conversion is written out
(:func:`reduced_groups`) so that runs in other units report the same numbers:

* p* = p d / k, p_k* = p_k d / k, tau* = tau d / k      (stresses)
* gamma_dot* = gamma_dot sqrt(rho d^3 / k)               (shear rate)
* I = gamma_dot d / sqrt(p / rho)                        (inertial number)
* T* = T / (gamma_dot d)^2,  T = sum m ``|v'|^2`` / (3 sum m)  (granular temperature)

Flow and sign conventions
-------------------------
The imposed flow is u = gamma_dot (y - y_lo) e_x (flow x, gradient y, vorticity z; the
:class:`mcdem.Box` Lees–Edwards convention). Stresses are compression positive (the engine's
sigma = (1/V)[sum m v' v' + sum l_c f_c], v' the peculiar velocity). A sheared material then
has sigma_xy < 0, and we report the shear stress as **tau = -(sigma_xy + sigma_yx) / 2 > 0**,
the effective friction mu_eff = tau / p, p = tr(sigma) / 3 and p_k = tr(sigma_kinetic) / 3.

Protocol
--------
1. Packing: :func:`mcdem.scenes.packing.periodic_packing` (random insertion + radius growth) at
   the target phi, cached on disk per (n, phi, std, seed).
2. Start: lab-frame velocities on the linear profile v_x = gamma_dot (y - y_lo).
3. Pre-shear: ``pre_strain`` of strain (observables are recorded but not averaged).
4. Steady-state detection on the pressure series, in windows of ``window_strain``: the run
   is steady when the means of the last two windows agree within two combined standard
   errors, ``|m_1 - m_2| <= 2 sqrt(e_1^2 + e_2^2)`` (errors by blocking, below) *and* within
   ``steady_rtol`` relative (a guard against noisy windows with huge error bars). If not
   steady after ``max_transient_strain``, sampling starts anyway and the result is flagged
   ``steady = False``. (The campaign table judges stationarity again on the sampled interval
   itself, :func:`~mcdem.scenes.shear.series.sample_halves`: the blocking error of a
   0.2-strain window is too small where p fluctuates on strain scales of 0.1-0.5, so this
   on-line test gives up on runs whose sampled averages do not drift.)
5. Sampling: ``sample_strain`` of strain, ``samples_per_strain`` samples per unit strain.
   Means carry Flyvbjerg–Petersen blocking errors (:func:`blocking_error`). With
   ``max_sample_strain`` > ``sample_strain`` the sample must also be steady itself: its two
   halves are tested with the criterion of step 4 and, where they disagree, the run goes on
   and the sample moves on by ``window_strain`` (same length; the samples it leaves behind
   count as transient) until they agree (``steady = True``) or ``max_sample_strain`` has
   been sampled since sampling began (``steady = False``); every test is in the summary's
   ``sample_drift``. A slow drift (a steady state that still remembers the preparation)
   then costs strain instead of biasing the mean.

Time step rule
--------------
dt = t_c / ``dt_fraction`` (default 50) with t_c = pi sqrt(m* / S_n) the half period of the
linearised contact at the expected overlap delta_e, m* = m / 2, and S_n the contact
stiffness there (Hertz: 2 E* sqrt(R* delta_e); Hooke: k). delta_e is the largest of

* the affine estimate of a compressed packing, d (1 - (phi_J / phi)^(1/3)), phi_J = 0.64;
* the Hertz collision overlap at the impact speed gamma_dot d (energy balance);
* 0.01 d (floor: dilute, slow flows).

Example:
    >>> p = ShearParams(phi=0.75, shear_rate_star=1e-3, n=200)
    >>> round(shear_timestep(p), 4) > 0
    True
"""

from .params import (
    CALIBRATED,
    MODELS,
    PHI_J,
    ShearParams,
    expected_overlap,
    make_model,
    material_for,
    reduced_groups,
    shear_timestep,
    stiffness_scale,
)
from .preparation import build_simulation, load_packing, packing_path
from .run import run_shear, steady_state_reached
from .series import PHASES, SERIES, sample_observables, summarize

__all__ = [
    "CALIBRATED",
    "ShearParams",
    "run_shear",
    "make_model",
    "shear_timestep",
    "reduced_groups",
    "steady_state_reached",
    "load_packing",
    "packing_path",
    "build_simulation",
    "MODELS",
    "PHI_J",
    "PHASES",
    "SERIES",
    "sample_observables",
    "summarize",
    "expected_overlap",
    "material_for",
    "stiffness_scale",
]
