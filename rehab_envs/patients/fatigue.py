"""Fatigue: the three-compartment controller model with rest recovery (3CC-r).

Xia & Frey-Law (2008, J Biomech 41:3046) divide a muscle's motor units into active M_A,
fatigued M_F and resting M_R fractions (M_A + M_F + M_R = 1)::

    dM_A/dt =  C(t) − F M_A
    dM_R/dt = −C(t) + R_e M_F
    dM_F/dt =  F M_A − R_e M_F

with the controller C(t) recruiting resting units to meet the target load TL (fraction of
maximum voluntary contraction)::

    M_A < TL and M_R > TL − M_A :  C = L_D (TL − M_A)
    M_A < TL and M_R ≤ TL − M_A :  C = L_D M_R
    M_A ≥ TL                    :  C = L_R (TL − M_A)

Looft, Herkert & Frey-Law (2018, J Biomech 77:16) add the rest-recovery multiplier r:
``R_e = r R`` while resting (TL = 0), ``R_e = R`` otherwise. Values used:

- F = 0.00912 s⁻¹, R = 0.00094 s⁻¹: Frey-Law, Looft & Heitsman (2012, J Biomech 45:1803),
  elbow, as recalled from their table — not re-checked here. Their abstract (checked)
  quotes the ankle pair F = 0.00589, R = 0.0182 s⁻¹ and the shoulder R = 0.00168 s⁻¹, but
  prints F_shoulder = 0.00058 s⁻¹, which would make the shoulder the least fatigable joint
  against the short shoulder endurance times the paper fits; it reads like a misprint of
  0.0182, so no shoulder value is used. The elbow values give the expected endurance:
  at 50 % MVC the reserve M_R = 0.5 is exhausted after ≈ 0.5/(F·0.5) ≈ 110 s.
- r = 15: Looft et al. 2018 for elbow, knee and ankle (30 for the hand), confirmed for
  the shoulder by Looft & Frey-Law 2020.
- L_D = L_R = 10 s⁻¹: Xia & Frey-Law 2008.

Within this suite *(ours)*: one 3CC-r per interaction coordinate; TL_i is the patient's
requested force over their capacity, ``min(|f_int,i| / capacity_i, 1)``; "resting" is
TL < 1 % (a moving limb is never at exactly zero load); the residual capacity
``1 − M_F`` scales the force limit. Known states (tests): sustained TL ≤ R/(F+R) settles at
M_A = TL, M_F = F·TL/R; a sustained larger TL ends at M_R = 0, M_A = R/(F+R),
M_F = F/(F+R); at rest M_F decays as e^{−rRt}. With the elbow rates these take minutes
to hours, so the ``fatiguing`` population uses larger F (a fatigable patient) to make
fatigue visible within an episode; it is a simulation device, not a fitted value.

Integration: explicit Euler, exact in the conserved sum; stable for L·dt < 1 (dt < 0.1 s).
"""
from __future__ import annotations

from numba import njit

L_D_PER_S = 10.0
L_R_PER_S = 10.0
REST_TARGET_LOAD = 0.01


@njit(cache=True)
def three_cc_r_1d(ma, mr, mf, tl, F, R, r, LD, LR, rest_tl, dt):
    """One Euler step of one muscle group; returns (M_A, M_R, M_F)."""
    if ma < tl:
        if mr > tl - ma:
            c = LD * (tl - ma)
        else:
            c = LD * mr
    else:
        c = LR * (tl - ma)
    re = r * R if tl < rest_tl else R
    fa = F * ma
    rf = re * mf
    return ma + dt * (c - fa), mr + dt * (-c + rf), mf + dt * (fa - rf)


@njit(cache=True)
def three_cc_r_step(MA, MR, MF, TL, F, R, r, LD, LR, rest_tl, dt):
    """Advance all coordinates' compartments by one Euler step (in place)."""
    for i in range(MA.shape[0]):
        MA[i], MR[i], MF[i] = three_cc_r_1d(MA[i], MR[i], MF[i], TL[i], F, R, r, LD, LR,
                                            rest_tl, dt)
