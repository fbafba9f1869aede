/* The bench's quarter car (rt_plant/model.py, QuarterCar) as an FMU model, operation for
 * operation: the same exact zero-order-hold matrices (quarter_car_tables.h, written by
 * rt_plant/fmu_export.py from the bench's own cache, per 1 mA of valve current and per tire
 * mode) and the same arithmetic in the same order, so the FMU reproduces the bench's plant
 * bit for bit.
 *
 * Per step of QC_STEP_S: the tire mode (contact or lifted off) is decided from the state and
 * the road at the step start (road_height, road_velocity); the propagation uses the road held
 * over the step: road_height_mid/road_velocity_mid when the parameter mid_step_road is true
 * (the bench samples the road at t + h/2), else road_height/road_velocity (a plain
 * zero-order hold, what a co-simulation master does by default). A communication step of n
 * plant steps runs n of them with the same inputs.
 *
 * Conventions (shared/notes/domain.md): z up; v_rel = v_B - v_W > 0 in rebound; spring
 * travel z_B - z_W > 0 in rebound; the damper force k_B v_rel acts as -k_B v_rel on the body;
 * wheel load = static load + c_W (z_0 - z_W) + k_W (v_0 - v_W), clamped at 0 (lift-off). */
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"
#include "quarter_car_tables.h"

/* The damper level of a current: round half to even (as Python's round), saturated. */
static int current_level(double current_a) {
    double level = nearbyint(current_a / QC_RESOLUTION_A);
    if (level < 0.0) return 0;
    if (level > (double)QC_TOP_LEVEL) return QC_TOP_LEVEL;
    return (int)level;
}

int model_initialize(ModelState *s, double r[], int b[], char *message, size_t size) {
    (void)r;
    (void)b;
    (void)message;
    (void)size;
    s->x[0] = s->x[1] = s->x[2] = s->x[3] = 0.0; /* static equilibrium */
    return 0;
}

int model_do_step(ModelState *s, double r[], int b[], double h, char *message, size_t size) {
    double n_real = nearbyint(h / QC_STEP_S);
    if (!(n_real >= 1.0) || fabs(n_real * QC_STEP_S - h) > 1e-6 * QC_STEP_S * n_real) {
        snprintf(message, size,
                 "communication step %.9g s is not a multiple of the plant step %.9g s "
                 "(the matrices are exact for that step only)",
                 h, QC_STEP_S);
        return -1;
    }
    double current = r[VR_DAMPER_CURRENT];
    double z0 = r[VR_ROAD_HEIGHT], v0 = r[VR_ROAD_VELOCITY];
    double zm = z0, vm = v0;
    if (b[VR_MID_STEP_ROAD - FMU_BOOLEAN_VR0]) {
        zm = r[VR_ROAD_HEIGHT_MID];
        vm = r[VR_ROAD_VELOCITY_MID];
    }
    if (!isfinite(current) || !isfinite(z0) || !isfinite(v0) || !isfinite(zm) || !isfinite(vm)) {
        snprintf(message, size, "an input is not finite");
        return -1;
    }
    int level = current_level(current);
    for (long k = 0; k < (long)n_real; k++) {
        const double *x = s->x;
        double x0 = x[0], x1 = x[1], x2 = x[2], x3 = x[3];
        int airborne = (QC_STATIC_N + QC_C_W * (z0 - x1) + QC_K_W * (v0 - x3)) < 0.0;
        const double *ad = QC_AD[airborne][level];
        const double *bd = QC_BD[airborne][level];
        s->x[0] = ad[0] * x0 + ad[1] * x1 + ad[2] * x2 + ad[3] * x3
                  + bd[0] * zm + bd[1] * vm + bd[2];
        s->x[1] = ad[4] * x0 + ad[5] * x1 + ad[6] * x2 + ad[7] * x3
                  + bd[3] * zm + bd[4] * vm + bd[5];
        s->x[2] = ad[8] * x0 + ad[9] * x1 + ad[10] * x2 + ad[11] * x3
                  + bd[6] * zm + bd[7] * vm + bd[8];
        s->x[3] = ad[12] * x0 + ad[13] * x1 + ad[14] * x2 + ad[15] * x3
                  + bd[9] * zm + bd[10] * vm + bd[11];
    }
    return 0;
}

void model_outputs(const ModelState *s, double r[], int b[]) {
    double zb = s->x[0], zw = s->x[1], vb = s->x[2], vw = s->x[3];
    double current = r[VR_DAMPER_CURRENT];
    double k_b = QC_KB[isfinite(current) ? current_level(current) : 0];
    double v_rel = vb - vw;
    double travel = zb - zw;
    double suspension = k_b * v_rel + QC_C_B * travel;
    double tire = QC_STATIC_N + QC_C_W * (r[VR_ROAD_HEIGHT] - zw)
                  + QC_K_W * (r[VR_ROAD_VELOCITY] - vw);
    int lifted = tire < 0.0;
    double contact = lifted ? 0.0 : tire;
    r[VR_BODY_ACCEL] = -suspension / QC_M_B;
    r[VR_WHEEL_ACCEL] = (suspension + contact - QC_STATIC_N) / QC_M_W;
    r[VR_WHEEL_LOAD] = contact;
    r[VR_SPRING_TRAVEL] = travel;
    r[VR_RELATIVE_VELOCITY] = v_rel;
    r[VR_BODY_VELOCITY] = vb;
    r[VR_WHEEL_VELOCITY] = vw;
    r[VR_BODY_POSITION] = zb;
    r[VR_WHEEL_POSITION] = zw;
    b[VR_LIFTED_OFF - FMU_BOOLEAN_VR0] = lifted;
}
