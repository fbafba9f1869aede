/* FMI 2.0 co-simulation interface of the quarter-car test plant (physics in model.c). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

#define GUID "{6c0b8f4e-7a61-4d0f-9a55-1f1e2c3d4b01}"

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED, ST_ERROR } Phase;

typedef struct {
    QcModel model;
    const fmi2CallbackFunctions *cb;
    char *name;
    int logging_on;
    Phase phase;
} Instance;

static void log_msg(Instance *inst, fmi2Status status, const char *category, const char *text) {
    if (inst->cb && inst->cb->logger && (inst->logging_on || status >= fmi2Discard)) {
        inst->cb->logger(inst->cb->componentEnvironment, inst->name, status, category, "%s",
                         text);
    }
}

static fmi2Status fail(Instance *inst, const char *text) {
    log_msg(inst, fmi2Error, "logStatusError", text);
    inst->phase = ST_ERROR;
    return fmi2Error;
}

static fmi2Status refuse(Instance *inst, const char *function) {
    char text[128];
    snprintf(text, sizeof text, "%s is not allowed in this state", function);
    log_msg(inst, fmi2Error, "logStatusError", text);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    (void)n;
    (void)categories;
    ((Instance *)c)->logging_on = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging_on) {
    (void)resources;
    (void)visible;
    if (!cb || !cb->logger) return NULL;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, GUID) != 0) {
        cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                   "%s", "wrong FMU type or GUID");
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->name = malloc(strlen(name ? name : "") + 1);
    if (!inst->name) {
        free(inst);
        return NULL;
    }
    strcpy(inst->name, name ? name : "");
    inst->cb = cb;
    inst->logging_on = logging_on;
    inst->phase = ST_INSTANTIATED;
    qc_defaults(&inst->model);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = c;
    if (!inst) return;
    free(inst->name);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    Instance *inst = c;
    (void)tol_defined;
    (void)tol;
    (void)stop_defined;
    (void)stop;
    if (inst->phase != ST_INSTANTIATED) return refuse(inst, "fmi2SetupExperiment");
    inst->model.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (inst->phase != ST_INSTANTIATED) return refuse(inst, "fmi2EnterInitializationMode");
    inst->phase = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (inst->phase != ST_INIT) return refuse(inst, "fmi2ExitInitializationMode");
    if (qc_initialize(&inst->model, inst->model.time) != 0) return fail(inst, inst->model.message);
    inst->phase = ST_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = c;
    if (inst->phase != ST_STEP && inst->phase != ST_ERROR) return refuse(inst, "fmi2Terminate");
    inst->phase = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = c;
    qc_defaults(&inst->model);
    inst->phase = ST_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < n; i++) {
        if (!qc_is_real(vr[i])) return refuse(inst, "fmi2GetReal of an unknown variable");
        value[i] = inst->model.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    Instance *inst = c;
    int outputs_stale = 0;
    for (size_t i = 0; i < n; i++) {
        if (qc_is_parameter(vr[i])) {
            if (inst->phase != ST_INSTANTIATED && inst->phase != ST_INIT)
                return refuse(inst, "fmi2SetReal of a fixed parameter");
        } else if (!qc_is_input(vr[i])) {
            return refuse(inst, "fmi2SetReal of a variable that is not an input or parameter");
        }
        inst->model.r[vr[i]] = value[i];
        outputs_stale = 1;
    }
    /* direct feedthrough: the outputs at this instant follow the new inputs */
    if (outputs_stale && inst->phase == ST_STEP) qc_outputs(&inst->model);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return n ? refuse(c, "fmi2GetInteger (the FMU has no Integer)") : fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return n ? refuse(c, "fmi2SetInteger (the FMU has no Integer)") : fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_LIFTED) return refuse(inst, "fmi2GetBoolean of an unknown variable");
        value[i] = inst->model.lifted ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return n ? refuse(c, "fmi2SetBoolean (no Boolean input)") : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    (void)vr;
    (void)value;
    return n ? refuse(c, "fmi2GetString (the FMU has no String)") : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    (void)vr;
    (void)value;
    return n ? refuse(c, "fmi2SetString (the FMU has no String)") : fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)state;
    return refuse(c, "fmi2GetFMUstate (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    (void)state;
    return refuse(c, "fmi2SetFMUstate (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)state;
    return refuse(c, "fmi2FreeFMUstate (canGetAndSetFMUstate is false)");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)state;
    (void)size;
    return refuse(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    (void)state;
    (void)bytes;
    (void)size;
    return refuse(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    (void)bytes;
    (void)size;
    (void)state;
    return refuse(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)dv;
    (void)dz;
    return refuse(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)n;
    (void)order;
    (void)value;
    return refuse(c, "fmi2SetRealInputDerivatives (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)n;
    (void)order;
    (void)value;
    return refuse(c, "fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Instance *inst = c;
    (void)no_set_prior;
    if (inst->phase != ST_STEP) return refuse(inst, "fmi2DoStep");
    if (qc_do_step(&inst->model, t, h) != 0) return fail(inst, inst->model.message);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return refuse(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return refuse(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = c;
    if (s != fmi2LastSuccessfulTime) return refuse(inst, "fmi2GetRealStatus");
    *value = inst->model.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return refuse(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *inst = c;
    if (s != fmi2Terminated) return refuse(inst, "fmi2GetBooleanStatus");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return refuse(c, "fmi2GetStringStatus");
}
