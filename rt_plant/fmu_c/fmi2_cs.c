/* FMI 2.0 co-simulation glue of the bench's exported plants: instance life cycle, get/set by
 * value reference with causality checks, doStep, FMU state, logging. The physics is in the
 * vehicle's model file (fmu_model.h). Written for rt_plant/fmu_export.py. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

typedef enum { PH_INSTANTIATED, PH_INIT, PH_STEP, PH_TERMINATED, PH_ERROR } Phase;

/* Everything an FMU state snapshot restores. */
typedef struct {
    ModelState model;
    double r[FMU_N_REAL];
    int b[FMU_N_BOOLEAN];
    double time;
    Phase phase;
} Core;

typedef struct {
    Core core;
    const fmi2CallbackFunctions *cb;
    char *name;
    int logging_on;
} Instance;

static void log_text(Instance *inst, fmi2Status status, const char *text) {
    if (inst->cb && inst->cb->logger && (inst->logging_on || status >= fmi2Discard))
        inst->cb->logger(inst->cb->componentEnvironment, inst->name, status,
                         status >= fmi2Discard ? "logStatusError" : "logAll", "%s", text);
}

static fmi2Status error(Instance *inst, const char *text) {
    log_text(inst, fmi2Error, text);
    return fmi2Error;
}

static fmi2Status not_now(Instance *inst, const char *function) {
    char text[160];
    snprintf(text, sizeof text, "%s is not allowed in this state", function);
    return error(inst, text);
}

static void set_start_values(Core *core) {
    memset(core, 0, sizeof *core);
    memcpy(core->r, fmu_real_start, sizeof core->r);
    memcpy(core->b, fmu_boolean_start, sizeof core->b);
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
    if (type != fmi2CoSimulation) {
        cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError", "%s",
                   "this FMU is for co-simulation only");
        return NULL;
    }
    if (!guid || strcmp(guid, FMU_GUID) != 0) {
        cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError", "%s",
                   "the GUID does not match this binary");
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    const char *label = name ? name : "";
    inst->name = malloc(strlen(label) + 1);
    if (!inst->name) {
        free(inst);
        return NULL;
    }
    strcpy(inst->name, label);
    inst->cb = cb;
    inst->logging_on = logging_on;
    set_start_values(&inst->core);
    inst->core.phase = PH_INSTANTIATED;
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
    if (inst->core.phase != PH_INSTANTIATED) return not_now(inst, "fmi2SetupExperiment");
    inst->core.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (inst->core.phase != PH_INSTANTIATED) return not_now(inst, "fmi2EnterInitializationMode");
    inst->core.phase = PH_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    char message[256] = "";
    Core *core = &inst->core;
    if (core->phase != PH_INIT) return not_now(inst, "fmi2ExitInitializationMode");
    if (model_initialize(&core->model, core->r, core->b, message, sizeof message) != 0) {
        core->phase = PH_ERROR;
        return error(inst, message);
    }
    model_outputs(&core->model, core->r, core->b);
    core->phase = PH_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = c;
    if (inst->core.phase != PH_STEP) return not_now(inst, "fmi2Terminate");
    inst->core.phase = PH_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = c;
    set_start_values(&inst->core);
    inst->core.phase = PH_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= FMU_N_REAL) return error(inst, "fmi2GetReal: no Real with this value reference");
        value[i] = inst->core.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    Instance *inst = c;
    Core *core = &inst->core;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= FMU_N_REAL) return error(inst, "fmi2SetReal: no Real with this value reference");
        int kind = fmu_real_kind[vr[i]];
        if (kind == KIND_PARAMETER) {
            if (core->phase != PH_INSTANTIATED && core->phase != PH_INIT)
                return error(inst, "fmi2SetReal: a fixed parameter after initialization");
        } else if (kind != KIND_INPUT) {
            return error(inst, "fmi2SetReal: an output or constant cannot be set");
        }
        core->r[vr[i]] = value[i];
    }
    if (n && core->phase == PH_STEP) model_outputs(&core->model, core->r, core->b);
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
    Instance *inst = c;
    for (size_t i = 0; i < n; i++) {
        unsigned int k = vr[i] - FMU_BOOLEAN_VR0;
        if (vr[i] < FMU_BOOLEAN_VR0 || k >= FMU_N_BOOLEAN)
            return error(inst, "fmi2GetBoolean: no Boolean with this value reference");
        value[i] = inst->core.b[k] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
    Instance *inst = c;
    Core *core = &inst->core;
    for (size_t i = 0; i < n; i++) {
        unsigned int k = vr[i] - FMU_BOOLEAN_VR0;
        if (vr[i] < FMU_BOOLEAN_VR0 || k >= FMU_N_BOOLEAN)
            return error(inst, "fmi2SetBoolean: no Boolean with this value reference");
        int kind = fmu_boolean_kind[k];
        if (kind == KIND_PARAMETER) {
            if (core->phase != PH_INSTANTIATED && core->phase != PH_INIT)
                return error(inst, "fmi2SetBoolean: a fixed parameter after initialization");
        } else if (kind != KIND_INPUT) {
            return error(inst, "fmi2SetBoolean: an output or constant cannot be set");
        }
        core->b[k] = value[i] ? 1 : 0;
    }
    if (n && core->phase == PH_STEP) model_outputs(&core->model, core->r, core->b);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return n ? error(c, "fmi2GetInteger: the FMU has no Integer") : fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return n ? error(c, "fmi2SetInteger: the FMU has no Integer") : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    (void)vr;
    (void)value;
    return n ? error(c, "fmi2GetString: the FMU has no String") : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    (void)vr;
    (void)value;
    return n ? error(c, "fmi2SetString: the FMU has no String") : fmi2OK;
}

/* FMU state: a copy of the core (no pointers inside, so serializing is a byte copy). */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Instance *inst = c;
    Core *copy = *state ? (Core *)*state : malloc(sizeof *copy);
    if (!copy) return error(inst, "fmi2GetFMUstate: out of memory");
    *copy = inst->core;
    *state = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Instance *inst = c;
    if (!state) return error(inst, "fmi2SetFMUstate: no state");
    inst->core = *(Core *)state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c;
    (void)state;
    *size = sizeof(Core);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    if (size != sizeof(Core) || !state) return error(c, "fmi2SerializeFMUstate: wrong size");
    memcpy(bytes, state, sizeof(Core));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    if (size != sizeof(Core)) return error(c, "fmi2DeSerializeFMUstate: wrong size");
    Core *copy = *state ? (Core *)*state : malloc(sizeof *copy);
    if (!copy) return error(c, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, bytes, sizeof(Core));
    *state = copy;
    return fmi2OK;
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
    return error(c, "fmi2GetDirectionalDerivative: not provided");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)n;
    (void)order;
    (void)value;
    return error(c, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)n;
    (void)order;
    (void)value;
    return error(c, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Instance *inst = c;
    Core *core = &inst->core;
    char message[256] = "";
    (void)no_set_prior;
    if (core->phase != PH_STEP) return not_now(inst, "fmi2DoStep");
    if (model_do_step(&core->model, core->r, core->b, h, message, sizeof message) != 0) {
        core->phase = PH_ERROR;
        return error(inst, message);
    }
    core->time = t + h;
    model_outputs(&core->model, core->r, core->b);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return error(c, "fmi2CancelStep: doStep never runs asynchronously");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return error(c, "fmi2GetStatus: doStep never runs asynchronously");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = c;
    if (s != fmi2LastSuccessfulTime) return error(inst, "fmi2GetRealStatus: unknown kind");
    *value = inst->core.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return error(c, "fmi2GetIntegerStatus: no integer status");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *inst = c;
    if (s != fmi2Terminated) return error(inst, "fmi2GetBooleanStatus: unknown kind");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return error(c, "fmi2GetStringStatus: no string status");
}
