/* The bench's quarter car as an FMU model (quarter_car.c): its state. */
#ifndef QUARTER_CAR_H
#define QUARTER_CAR_H

/* x = [z_B, z_W, v_B, v_W]: deviations from static equilibrium (m, m, m/s, m/s), z up. */
typedef struct {
    double x[4];
} ModelState;

#endif
