/* Quarter-car test plant for the bench's FMU backend: the physics core shared by the FMI 2.0
 * (fmi2.c) and FMI 3.0 (fmi3.c) co-simulation interfaces.
 *
 * Written apart from the bench's own model (rt_plant/model.py) on purpose, so that two
 * implementations can be compared: absolute heights above the road datum with the springs'
 * free lengths and gravity written out (the bench uses deviations from static equilibrium),
 * and classical Runge-Kutta 4 with a fixed internal step (the bench uses the exact
 * zero-order hold). Same physics: the paper's Table I, the damper linear in the valve current
 * between k_hard at 0 A and k_soft at I_soft, a tire that cannot pull (contact force clamped at
 * 0, lift-off).
 *
 * Sign conventions (shared/notes/domain.md): heights positive upward; v_rel = v_body - v_wheel,
 * > 0 in rebound; spring travel = extension of the suspension from its static length, > 0 in
 * rebound; the damper force k v_rel acts downward on the body and upward on the wheel.
 * Inputs are held over a communication step (the master's zero-order hold).
 */
#ifndef QC_MODEL_H
#define QC_MODEL_H

/* Value references. FMI 3.0 wants them unique across all variables, so the one Boolean has
 * its own number too. */
enum {
    /* parameters (fixed) */
    VR_M_BODY = 0,      /* kg */
    VR_M_WHEEL = 1,     /* kg */
    VR_C_BODY = 2,      /* N/m, body spring */
    VR_C_TIRE = 3,      /* N/m, tire stiffness */
    VR_K_TIRE = 4,      /* N.s/m, tire damping */
    VR_K_HARD = 5,      /* N.s/m, damper at 0 A */
    VR_K_SOFT = 6,      /* N.s/m, damper at I_soft */
    VR_I_SOFT = 7,      /* A */
    VR_GRAVITY = 8,     /* m/s2 */
    VR_H_INTERNAL = 9,  /* s, RK4 step; a communication step must be a multiple of it */
    VR_FAIL_AT = 10,    /* s, a doStep that would pass this time fails (< 0: never); for tests */
    /* inputs */
    VR_CURRENT = 20,    /* A, damper valve current */
    VR_ROAD_Z = 21,     /* m, road height */
    VR_ROAD_V = 22,     /* m/s, road vertical velocity */
    /* outputs */
    VR_A_BODY = 30,     /* m/s2 */
    VR_A_WHEEL = 31,    /* m/s2 */
    VR_F_TIRE = 32,     /* N, wheel load, static load included, >= 0 */
    VR_TRAVEL = 33,     /* m, > 0 rebound */
    VR_V_BODY = 34,     /* m/s */
    VR_V_WHEEL = 35,    /* m/s */
    VR_V_REL = 36,      /* m/s, > 0 rebound */
    VR_F_DYN = 37,      /* N, wheel load minus the static load (for map tests: offset) */
    VR_TRAVEL_MM = 38,  /* mm, > 0 in COMPRESSION (for map tests: unit and sign) */
    N_REAL = 39,
    VR_LIFTED = 40      /* Boolean output: the tire carries no load */
};

typedef struct {
    double r[N_REAL];     /* every Real by value reference */
    int lifted;
    double y[4];          /* body height, wheel height above the road datum (m); their rates */
    double static_length; /* body height minus wheel height at rest (m) */
    double time;          /* s */
    int initialized;
    char message[256];    /* the last error, for the interface to log */
} QcModel;

void qc_defaults(QcModel *m);
int qc_is_parameter(unsigned int vr);
int qc_is_input(unsigned int vr);
int qc_is_real(unsigned int vr);
/* 0 or -1 with m->message set. */
int qc_initialize(QcModel *m, double start_time);
int qc_do_step(QcModel *m, double t, double h);
void qc_outputs(QcModel *m);

#endif
