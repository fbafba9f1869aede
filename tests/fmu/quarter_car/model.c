/* Physics of the quarter-car test plant (see model.h). */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* Free (unloaded) lengths: only their existence matters, the values set the datum. */
#define FREE_TIRE_RADIUS_M 0.30
#define FREE_SPRING_LENGTH_M 0.55

void qc_defaults(QcModel *m) {
    memset(m, 0, sizeof *m);
    m->r[VR_M_BODY] = 380.0;
    m->r[VR_M_WHEEL] = 31.0;
    m->r[VR_C_BODY] = 29000.0;
    m->r[VR_C_TIRE] = 228000.0;
    m->r[VR_K_TIRE] = 400.0;
    m->r[VR_K_HARD] = 6000.0;
    m->r[VR_K_SOFT] = 1500.0;
    m->r[VR_I_SOFT] = 1.6;
    m->r[VR_GRAVITY] = 9.81;
    m->r[VR_H_INTERNAL] = 2.5e-4;
    m->r[VR_FAIL_AT] = -1.0;
}

int qc_is_parameter(unsigned int vr) { return vr <= VR_FAIL_AT; }

int qc_is_input(unsigned int vr) { return vr >= VR_CURRENT && vr <= VR_ROAD_V; }

int qc_is_real(unsigned int vr) {
    return vr <= VR_FAIL_AT || (vr >= VR_CURRENT && vr <= VR_ROAD_V) ||
           (vr >= VR_A_BODY && vr <= VR_TRAVEL_MM);
}

static double damping(const QcModel *m) {
    const double *p = m->r;
    double share = p[VR_CURRENT] / p[VR_I_SOFT];
    if (share < 0.0) share = 0.0;
    if (share > 1.0) share = 1.0;
    return p[VR_K_HARD] + (p[VR_K_SOFT] - p[VR_K_HARD]) * share;
}

/* Forces on the body from the suspension (upward positive) and on the wheel from the tire. */
static void forces(const QcModel *m, const double y[4], double *suspension, double *tire_raw) {
    const double *p = m->r;
    double length = y[0] - y[1];
    *suspension = p[VR_C_BODY] * (FREE_SPRING_LENGTH_M - length) - damping(m) * (y[2] - y[3]);
    *tire_raw = p[VR_C_TIRE] * (FREE_TIRE_RADIUS_M - (y[1] - p[VR_ROAD_Z])) +
                p[VR_K_TIRE] * (p[VR_ROAD_V] - y[3]);
}

static void derivatives(const QcModel *m, const double y[4], double dy[4]) {
    const double *p = m->r;
    double suspension, tire;
    forces(m, y, &suspension, &tire);
    if (tire < 0.0) tire = 0.0; /* the tire cannot pull */
    dy[0] = y[2];
    dy[1] = y[3];
    dy[2] = suspension / p[VR_M_BODY] - p[VR_GRAVITY];
    dy[3] = (tire - suspension) / p[VR_M_WHEEL] - p[VR_GRAVITY];
}

int qc_initialize(QcModel *m, double start_time) {
    const double *p = m->r;
    const int positive[] = {VR_M_BODY, VR_M_WHEEL, VR_C_BODY, VR_C_TIRE,
                            VR_K_HARD, VR_K_SOFT, VR_I_SOFT, VR_GRAVITY, VR_H_INTERNAL};
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++) {
        if (!(p[positive[i]] > 0.0)) {
            snprintf(m->message, sizeof m->message,
                     "parameter with value reference %d must be > 0, got %g", positive[i],
                     p[positive[i]]);
            return -1;
        }
    }
    /* Static equilibrium on a flat road at height 0: the tire carries the whole corner, the
     * spring the body. */
    double g = p[VR_GRAVITY];
    double wheel = FREE_TIRE_RADIUS_M - (p[VR_M_BODY] + p[VR_M_WHEEL]) * g / p[VR_C_TIRE];
    double length = FREE_SPRING_LENGTH_M - p[VR_M_BODY] * g / p[VR_C_BODY];
    m->y[0] = wheel + length + p[VR_ROAD_Z];
    m->y[1] = wheel + p[VR_ROAD_Z];
    m->y[2] = 0.0;
    m->y[3] = 0.0;
    m->static_length = length;
    m->time = start_time;
    m->initialized = 1;
    qc_outputs(m);
    return 0;
}

static void rk4(QcModel *m, double h) {
    double k1[4], k2[4], k3[4], k4[4], tmp[4];
    int i;
    derivatives(m, m->y, k1);
    for (i = 0; i < 4; i++) tmp[i] = m->y[i] + 0.5 * h * k1[i];
    derivatives(m, tmp, k2);
    for (i = 0; i < 4; i++) tmp[i] = m->y[i] + 0.5 * h * k2[i];
    derivatives(m, tmp, k3);
    for (i = 0; i < 4; i++) tmp[i] = m->y[i] + h * k3[i];
    derivatives(m, tmp, k4);
    for (i = 0; i < 4; i++) m->y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

int qc_do_step(QcModel *m, double t, double h) {
    const double *p = m->r;
    double h_int = p[VR_H_INTERNAL];
    if (!(h > 0.0)) {
        snprintf(m->message, sizeof m->message, "communication step %g s is not > 0", h);
        return -1;
    }
    double n_real = floor(h / h_int + 0.5);
    if (n_real < 1.0 || fabs(n_real * h_int - h) > 1e-9 * h) {
        snprintf(m->message, sizeof m->message,
                 "communication step %.9g s is not a multiple of the internal step %.9g s", h,
                 h_int);
        return -1;
    }
    if (fabs(t - m->time) > 1e-9 * (1.0 + fabs(t))) {
        snprintf(m->message, sizeof m->message,
                 "doStep at t = %.9g s, but the plant is at t = %.9g s", t, m->time);
        return -1;
    }
    if (p[VR_FAIL_AT] >= 0.0 && t + h > p[VR_FAIL_AT]) {
        snprintf(m->message, sizeof m->message,
                 "injected failure: the step from t = %.9g s passes fail_at = %.9g s", t,
                 p[VR_FAIL_AT]);
        return -1;
    }
    long n = (long)n_real;
    double sub = h / (double)n;
    for (long i = 0; i < n; i++) rk4(m, sub);
    for (int i = 0; i < 4; i++) {
        if (!isfinite(m->y[i])) {
            snprintf(m->message, sizeof m->message, "the state is not finite after t = %.9g s",
                     t + h);
            return -1;
        }
    }
    m->time = t + h;
    qc_outputs(m);
    return 0;
}

void qc_outputs(QcModel *m) {
    double *p = m->r;
    double suspension, tire, dy[4];
    forces(m, m->y, &suspension, &tire);
    derivatives(m, m->y, dy);
    double static_load = (p[VR_M_BODY] + p[VR_M_WHEEL]) * p[VR_GRAVITY];
    m->lifted = tire < 0.0;
    double load = m->lifted ? 0.0 : tire;
    double travel = (m->y[0] - m->y[1]) - m->static_length;
    p[VR_A_BODY] = dy[2];
    p[VR_A_WHEEL] = dy[3];
    p[VR_F_TIRE] = load;
    p[VR_TRAVEL] = travel;
    p[VR_V_BODY] = m->y[2];
    p[VR_V_WHEEL] = m->y[3];
    p[VR_V_REL] = m->y[2] - m->y[3];
    p[VR_F_DYN] = load - static_load;
    p[VR_TRAVEL_MM] = -1000.0 * travel;
}
