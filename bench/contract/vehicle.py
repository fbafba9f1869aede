"""The nominal vehicle data sheet every process starts from: the paper's Table I (one corner,
front left) and the damper's two ends. The plant's parameter defaults and the controller's
calibration defaults both come from here, so the two cannot drift apart; each can still be
given other values (a plant of another car, a controller calibrated differently).

SI units. z positive upward (shared/notes/domain.md).
"""

from __future__ import annotations

GRAVITY_MPS2 = 9.81

BODY_MASS_KG = 380.0
"""m_B: the body mass carried by one corner."""
WHEEL_MASS_KG = 31.0
"""m_W: the unsprung mass of one corner."""
BODY_SPRING_N_PER_M = 29_000.0
"""c_B: the body spring."""
TIRE_STIFFNESS_N_PER_M = 228_000.0
"""c_W: the tire's vertical stiffness."""
TIRE_DAMPING_NS_PER_M = 400.0
"""k_W: the tire's damping."""

DAMPING_HARD_NS_PER_M = 6000.0
"""k_B at 0 A valve current: hard, and the de-energised fail-safe."""
DAMPING_SOFT_NS_PER_M = 1500.0
"""k_B at CURRENT_SOFT_A: soft."""
CURRENT_SOFT_A = 1.6
"""The valve current of the soft end (the paper's ECU switches 0 or 1.6 A)."""

STATIC_WHEEL_LOAD_N = (BODY_MASS_KG + WHEEL_MASS_KG) * GRAVITY_MPS2
"""(m_B + m_W) g: the wheel load at rest, 4031.91 N."""

# ----------------------------------------------------------------------------- the full car
# The full car (rt_plant.full_car): four corners of Table I under one rigid body of four times
# a corner's body mass, on the geometry of a mid-size sedan. Axes (ISO 8855): x forward, y to
# the left, z up; the CG's position is given from the front axle and the centre line.
#
# Where the figures come from. Wheelbase and track widths are the catalogue figures of a
# C/D-segment sedan of the 2010s (VW Passat B8: wheelbase 2791 mm, track 1584 mm front and
# 1568 mm rear), rounded to 5 mm. The CG sits at 45 % of the wheelbase behind the front axle,
# the 55/45 front/rear static split typical of a front-engined car. The pitch inertia follows
# from a dynamic index DI = k_y^2 / (a b) = 1 (Gillespie, Fundamentals of Vehicle Dynamics,
# ch. 5: DI near 1 for modern cars, which decouples the front and rear ride), so I_yy = m a b;
# the roll inertia from a roll radius of gyration k_x = 0.6 m (about 0.38 track widths, the
# usual range for a sedan body being 0.35-0.45), I_xx = m k_x^2. They are representative
# figures for the class, not a measured vehicle.

FULL_CAR_BODY_MASS_KG = 4 * BODY_MASS_KG
"""The sprung mass of the full car: four corners of Table I, 1520 kg."""
WHEELBASE_M = 2.790
"""Front to rear axle (m)."""
TRACK_FRONT_M = 1.585
"""Front wheel centre to wheel centre (m)."""
TRACK_REAR_M = 1.570
"""Rear wheel centre to wheel centre (m)."""
CG_BEHIND_FRONT_AXLE_M = 0.45 * WHEELBASE_M
"""a: the CG's distance behind the front axle (m), 1.2555 m; b = wheelbase - a."""
CG_LEFT_OF_CENTRE_M = 0.0
"""The CG's lateral offset from the centre line (m, > 0 to the left)."""
ROLL_RADIUS_OF_GYRATION_M = 0.6
"""k_x of the body about its longitudinal axis through the CG (m)."""
PITCH_INERTIA_KG_M2 = (
    FULL_CAR_BODY_MASS_KG * CG_BEHIND_FRONT_AXLE_M * (WHEELBASE_M - CG_BEHIND_FRONT_AXLE_M)
)
"""I_yy = m a b (dynamic index 1): 2928 kg m^2."""
ROLL_INERTIA_KG_M2 = FULL_CAR_BODY_MASS_KG * ROLL_RADIUS_OF_GYRATION_M**2
"""I_xx = m k_x^2: 547 kg m^2."""
STATIC_WHEEL_LOAD_FRONT_N = (
    FULL_CAR_BODY_MASS_KG * (WHEELBASE_M - CG_BEHIND_FRONT_AXLE_M) / WHEELBASE_M / 2.0
    + WHEEL_MASS_KG
) * GRAVITY_MPS2
"""A front wheel's load at rest (N) by the lever rule (exact for a CG on the centre line):
4404.69 N with the default geometry."""
STATIC_WHEEL_LOAD_REAR_N = (
    FULL_CAR_BODY_MASS_KG * CG_BEHIND_FRONT_AXLE_M / WHEELBASE_M / 2.0 + WHEEL_MASS_KG
) * GRAVITY_MPS2
"""A rear wheel's load at rest (N): 3659.13 N with the default geometry."""
