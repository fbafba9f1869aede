/* FMI 3.0 co-simulation interface of the quarter-car test plant (physics in model.c). The
 * functions FMI 3.0 requires but this plant does not support are at the end: each logs and
 * returns fmi3Error. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

#define TOKEN "{6c0b8f4e-7a61-4d0f-9a55-1f1e2c3d4b03}"
#define VR_TIME 999

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED, ST_ERROR } Phase;

typedef struct {
    QcModel model;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int logging_on;
    Phase phase;
} Instance;

static void log_msg(Instance *inst, fmi3Status status, const char *text) {
    if (inst->log && (inst->logging_on || status >= fmi3Discard))
        inst->log(inst->env, status, "logStatusError", text);
}

static fmi3Status fail(Instance *inst, const char *text) {
    log_msg(inst, fmi3Error, text);
    inst->phase = ST_ERROR;
    return fmi3Error;
}

static fmi3Status refuse(fmi3Instance instance, const char *function) {
    char text[128];
    snprintf(text, sizeof text, "%s is not supported or not allowed in this state", function);
    log_msg(instance, fmi3Error, text);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    ((Instance *)instance)->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    if (!instantiationToken || strcmp(instantiationToken, TOKEN) != 0 || eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "wrong instantiation token, or event mode requested");
        return NULL;
    }
    Instance *inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->env = instanceEnvironment;
    inst->log = logMessage;
    inst->logging_on = loggingOn;
    inst->phase = ST_INSTANTIATED;
    qc_defaults(&inst->model);
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *inst = instance;
    if (inst->phase != ST_INSTANTIATED) return refuse(inst, "fmi3EnterInitializationMode");
    inst->model.time = startTime;
    inst->phase = ST_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *inst = instance;
    if (inst->phase != ST_INIT) return refuse(inst, "fmi3ExitInitializationMode");
    if (qc_initialize(&inst->model, inst->model.time) != 0) return fail(inst, inst->model.message);
    inst->phase = ST_STEP;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    Instance *inst = instance;
    return inst->phase == ST_STEP ? fmi3OK : refuse(inst, "fmi3EnterStepMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *inst = instance;
    if (inst->phase != ST_STEP && inst->phase != ST_ERROR) return refuse(inst, "fmi3Terminate");
    inst->phase = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *inst = instance;
    qc_defaults(&inst->model);
    inst->phase = ST_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    Instance *inst = instance;
    if (nValues != nValueReferences) return refuse(inst, "fmi3GetFloat64 of arrays");
    for (size_t i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        if (vr == VR_TIME) {
            values[i] = inst->model.time;
        } else if (qc_is_real(vr)) {
            values[i] = inst->model.r[vr];
        } else {
            return refuse(inst, "fmi3GetFloat64 of an unknown variable");
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    Instance *inst = instance;
    if (nValues != nValueReferences) return refuse(inst, "fmi3SetFloat64 of arrays");
    for (size_t i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        if (qc_is_parameter(vr)) {
            if (inst->phase != ST_INSTANTIATED && inst->phase != ST_INIT)
                return refuse(inst, "fmi3SetFloat64 of a fixed parameter");
        } else if (!qc_is_input(vr)) {
            return refuse(inst, "fmi3SetFloat64 of a variable that is not an input or parameter");
        }
        inst->model.r[vr] = values[i];
    }
    if (nValueReferences && inst->phase == ST_STEP) qc_outputs(&inst->model);
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    Instance *inst = instance;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] != VR_LIFTED) return refuse(inst, "fmi3GetBoolean");
        values[i] = inst->model.lifted ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *inst = instance;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    if (inst->phase != ST_STEP) return refuse(inst, "fmi3DoStep");
    int failed = qc_do_step(&inst->model, currentCommunicationPoint, communicationStepSize);
    *lastSuccessfulTime = inst->model.time;
    return failed ? fail(inst, inst->model.message) : fmi3OK;
}

/* Required by FMI 3.0, not supported here. */
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return refuse(instance, "fmi3EnterEventMode"); }
fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3Float32 values[], size_t nValues) { return refuse(instance, "fmi3GetFloat32"); }
fmi3Status fmi3GetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
    nValueReferences, fmi3Int8 values[], size_t nValues) { return refuse(instance, "fmi3GetInt8"); }
fmi3Status fmi3GetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3UInt8 values[], size_t nValues) { return refuse(instance, "fmi3GetUInt8"); }
fmi3Status fmi3GetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3Int16 values[], size_t nValues) { return refuse(instance, "fmi3GetInt16"); }
fmi3Status fmi3GetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3UInt16 values[], size_t nValues) { return refuse(instance, "fmi3GetUInt16"); }
fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3Int32 values[], size_t nValues) { return refuse(instance, "fmi3GetInt32"); }
fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3UInt32 values[], size_t nValues) { return refuse(instance, "fmi3GetUInt32"); }
fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3Int64 values[], size_t nValues) { return refuse(instance, "fmi3GetInt64"); }
fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3UInt64 values[], size_t nValues) { return refuse(instance, "fmi3GetUInt64"); }
fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3String values[], size_t nValues) { return refuse(instance, "fmi3GetString"); }
fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues) { return refuse(instance, "fmi3GetBinary"); }
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, fmi3Clock values[]) { return refuse(instance, "fmi3GetClock"); }
fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3Float32 values[], size_t nValues) { return refuse(instance, "fmi3SetFloat32"); }
fmi3Status fmi3SetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
    nValueReferences, const fmi3Int8 values[], size_t nValues) { return refuse(instance, "fmi3SetInt8"); }
fmi3Status fmi3SetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3UInt8 values[], size_t nValues) { return refuse(instance, "fmi3SetUInt8"); }
fmi3Status fmi3SetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3Int16 values[], size_t nValues) { return refuse(instance, "fmi3SetInt16"); }
fmi3Status fmi3SetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3UInt16 values[], size_t nValues) { return refuse(instance, "fmi3SetUInt16"); }
fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3Int32 values[], size_t nValues) { return refuse(instance, "fmi3SetInt32"); }
fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3UInt32 values[], size_t nValues) { return refuse(instance, "fmi3SetUInt32"); }
fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3Int64 values[], size_t nValues) { return refuse(instance, "fmi3SetInt64"); }
fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3UInt64 values[], size_t nValues) { return refuse(instance, "fmi3SetUInt64"); }
fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3Boolean values[], size_t nValues) { return refuse(instance, "fmi3SetBoolean"); }
fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3String values[], size_t nValues) { return refuse(instance, "fmi3SetString"); }
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t
    nValues) { return refuse(instance, "fmi3SetBinary"); }
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
    size_t nValueReferences, const fmi3Clock values[]) { return refuse(instance, "fmi3SetClock"); }
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference
    valueReference, size_t* nDependencies) { return refuse(instance, "fmi3GetNumberOfVariableDependencies"); }
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
    size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t
    elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies) { return refuse(instance, "fmi3GetVariableDependencies"); }
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) { return refuse(instance, "fmi3GetFMUState"); }
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) { return refuse(instance, "fmi3SetFMUState"); }
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) { return refuse(instance, "fmi3FreeFMUState"); }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t*
    size) { return refuse(instance, "fmi3SerializedFMUStateSize"); }
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte
    serializedState[], size_t size) { return refuse(instance, "fmi3SerializeFMUState"); }
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
    size_t size, fmi3FMUState* FMUState) { return refuse(instance, "fmi3DeserializeFMUState"); }
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference
    unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const
    fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) { return refuse(instance, "fmi3GetDirectionalDerivative"); }
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64
    seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) { return refuse(instance, "fmi3GetAdjointDerivative"); }
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return refuse(instance, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return refuse(instance, "fmi3ExitConfigurationMode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference
    valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier
    qualifiers[]) { return refuse(instance, "fmi3GetIntervalDecimal"); }
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference
    valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
    fmi3IntervalQualifier qualifiers[]) { return refuse(instance, "fmi3GetIntervalFraction"); }
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference
    valueReferences[], size_t nValueReferences, fmi3Float64 shifts[]) { return refuse(instance, "fmi3GetShiftDecimal"); }
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference
    valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) { return refuse(instance, "fmi3GetShiftFraction"); }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference
    valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[]) { return refuse(instance, "fmi3SetIntervalDecimal"); }
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference
    valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64
    resolutions[]) { return refuse(instance, "fmi3SetIntervalFraction"); }
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference
    valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[]) { return refuse(instance, "fmi3SetShiftDecimal"); }
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference
    valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64
    resolutions[]) { return refuse(instance, "fmi3SetShiftFraction"); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { return refuse(instance, "fmi3EvaluateDiscreteStates"); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean*
    discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean*
    nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged,
    fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) { return refuse(instance, "fmi3UpdateDiscreteStates"); }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { return refuse(instance, "fmi3EnterContinuousTimeMode"); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean
    noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean*
    terminateSimulation) { return refuse(instance, "fmi3CompletedIntegratorStep"); }
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { return refuse(instance, "fmi3SetTime"); }
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
    size_t nContinuousStates) { return refuse(instance, "fmi3SetContinuousStates"); }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
    size_t nContinuousStates) { return refuse(instance, "fmi3GetContinuousStateDerivatives"); }
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t
    nEventIndicators) { return refuse(instance, "fmi3GetEventIndicators"); }
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t
    nContinuousStates) { return refuse(instance, "fmi3GetContinuousStates"); }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
    size_t nContinuousStates) { return refuse(instance, "fmi3GetNominalsOfContinuousStates"); }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) { return refuse(instance, "fmi3GetNumberOfEventIndicators"); }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) { return refuse(instance, "fmi3GetNumberOfContinuousStates"); }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference
    valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
    size_t nValues) { return refuse(instance, "fmi3GetOutputDerivatives"); }
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
    fmi3Float64 activationTime) { return refuse(instance, "fmi3ActivateModelPartition"); }
