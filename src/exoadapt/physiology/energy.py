"""Muscle metabolic power from the model of Umberger, Gerritsen & Martin (2003).

Umberger BR, Gerritsen KGM, Martin PE (2003), "A model of human muscle energy
expenditure", Comput. Methods Biomech. Biomed. Eng. 6(2):99-111. Per kilogram of muscle,
the rate of energy liberation is heat plus mechanical work,
``E = h_AM + h_SL + w`` (W/kg):

* activation and maintenance: ``h_AM = (1.28 FT + 25) A^0.6 S``, with ``FT`` the
  fast-twitch percentage, ``S = 1.5`` for aerobic work; beyond the optimal fibre length it
  scales by ``0.4 + 0.6 FL`` (fewer cross-bridges);
* shortening (fibre velocity ``v < 0``, in optimal lengths per second):
  ``h_SL = (-alpha_ST v (1 - FT/100) - alpha_FT v FT/100) A^2 S`` with
  ``alpha_ST = 100 / v_max,ST`` and ``alpha_FT = 153 / v_max,FT``, ``v_max,FT = 12 L0/s``,
  ``v_max,ST = v_max,FT / 2.5``; lengthening: ``h_SL = 4 alpha_ST v A S``; beyond the optimal
  length both scale by ``FL``;
* mechanical work of the fibre: ``w = -F_CE v_CE / m``;
* heat (``h_AM + h_SL``) is floored at 1 W/kg, as in the paper.

``A`` is the activation (here equal to the excitation: the activations come from static
optimisation, which has no dynamics). Muscle mass ``m = rho F0 L0 / sigma`` with the
paper's specific tension ``sigma = 0.25 MPa`` and density ``rho = 1059.7 kg/m^3``. The
fibre-type split of the elbow muscles is not in MyoArm; half fast-twitch
(``FAST_TWITCH_PERCENT``) is the adult average (Johnson et al. 1973, J. Neurol. Sci.
18:111, report mixed fibre types for the arm muscles).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from exoadapt.physiology.myoarm import Activations, ElbowMuscles, MusclePoint

SPECIFIC_TENSION_PA = 0.25e6
MUSCLE_DENSITY_KG_M3 = 1059.7
AEROBIC_SCALE = 1.5
V_MAX_FAST_L0_S = 12.0
V_MAX_SLOW_L0_S = V_MAX_FAST_L0_S / 2.5
FAST_TWITCH_PERCENT = 50.0
MIN_HEAT_W_KG = 1.0


@dataclass(frozen=True)
class MetabolicPower:
    """Metabolic power of M muscles along N samples, in watts."""

    total_w: NDArray[np.float64]  # (N,) summed over the muscles
    per_muscle_w: NDArray[np.float64]  # (N, M)
    heat_w: NDArray[np.float64]  # (N, M) activation-maintenance + shortening-lengthening
    work_w: NDArray[np.float64]  # (N, M) positive when the fibre shortens under tension


def muscle_mass_kg(max_force_n: NDArray[np.floating], optimal_length_m: NDArray[np.floating]):
    """Mass from physiological cross-section (F0 / sigma) times optimal length and density."""
    return (
        np.asarray(max_force_n) / SPECIFIC_TENSION_PA * np.asarray(optimal_length_m)
    ) * MUSCLE_DENSITY_KG_M3


def umberger_2003(
    activation: NDArray[np.floating],
    fibre_length: NDArray[np.floating],
    fibre_velocity_l0_s: NDArray[np.floating],
    force_length: NDArray[np.floating],
    fibre_force_n: NDArray[np.floating],
    fibre_velocity_m_s: NDArray[np.floating],
    mass_kg: NDArray[np.floating],
    fast_twitch_percent: float = FAST_TWITCH_PERCENT,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Heat and work rates in W (arrays broadcast per muscle); see the module doc."""
    a = np.clip(np.asarray(activation, dtype=np.float64), 0.0, 1.0)
    lengthened = np.asarray(fibre_length) > 1.0
    fl = np.asarray(force_length, dtype=np.float64)
    v = np.asarray(fibre_velocity_l0_s, dtype=np.float64)
    ft = fast_twitch_percent / 100.0

    maintenance = (128.0 * ft + 25.0) * a**0.6 * AEROBIC_SCALE
    maintenance = np.where(lengthened, maintenance * (0.4 + 0.6 * fl), maintenance)

    alpha_slow = 4.0 * 25.0 / V_MAX_SLOW_L0_S
    alpha_fast = 153.0 / V_MAX_FAST_L0_S
    shortening = (-alpha_slow * v * (1.0 - ft) - alpha_fast * v * ft) * a**2 * AEROBIC_SCALE
    lengthening = 4.0 * alpha_slow * v * a * AEROBIC_SCALE
    sl = np.where(v < 0.0, shortening, lengthening)
    sl = np.where(lengthened, sl * fl, sl)

    mass = np.asarray(mass_kg, dtype=np.float64)
    heat = np.maximum(maintenance + sl, MIN_HEAT_W_KG) * mass
    work = -np.asarray(fibre_force_n, dtype=np.float64) * np.asarray(fibre_velocity_m_s)
    return heat, work


def elbow_metabolic_power(
    muscles: ElbowMuscles, point: MusclePoint, activations: Activations
) -> MetabolicPower:
    """The elbow muscles' metabolic power along a motion (static-optimisation activations)."""
    a = activations.activation
    heat, work = umberger_2003(
        activation=a,
        fibre_length=point.fibre_length,
        fibre_velocity_l0_s=point.fibre_velocity_m_s / muscles.optimal_length_m,
        force_length=point.force_length,
        fibre_force_n=a * point.active_force_n,
        fibre_velocity_m_s=point.fibre_velocity_m_s,
        mass_kg=muscle_mass_kg(muscles.max_force_n, muscles.optimal_length_m),
    )
    per_muscle = heat + work
    return MetabolicPower(
        total_w=per_muscle.sum(axis=1), per_muscle_w=per_muscle, heat_w=heat, work_w=work
    )
