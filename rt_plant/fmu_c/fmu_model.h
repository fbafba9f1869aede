/* The interface between the FMI 2.0 co-simulation glue (fmi2_cs.c) and one vehicle model of
 * the bench (quarter_car.c, ...), for FMUs exported by rt_plant/fmu_export.py.
 *
 * Variables live in two arrays the glue owns: r[] (Reals, value reference = index) and b[]
 * (Booleans, value reference = FMU_BOOLEAN_VR0 + index). fmu_config.h, generated per export,
 * says which are parameters, inputs, outputs or constants, gives their start values and
 * includes the vehicle's header (its ModelState). */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stddef.h>

#include "fmu_config.h"

enum { KIND_PARAMETER = 0, KIND_INPUT = 1, KIND_OUTPUT = 2, KIND_CONSTANT = 3 };

/* At the end of initialization: the initial state from parameters and inputs. 0, or -1 with
 * a message. */
int model_initialize(ModelState *s, double r[], int b[], char *message, size_t size);
/* One communication step of h seconds with the inputs held. 0, or -1 with a message (a step
 * size the model cannot take, a non-finite input or state). */
int model_do_step(ModelState *s, double r[], int b[], double h, char *message, size_t size);
/* The outputs at the present instant from the state and the present inputs. */
void model_outputs(const ModelState *s, double r[], int b[]);

#endif
