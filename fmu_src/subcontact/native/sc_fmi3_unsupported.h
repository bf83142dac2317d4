/*
 * The FMI 3.0 interfaces and functions our co-simulation FMUs do not support, shared by the standalone FMI 3.0
 * layer (fmi3.c) and the FMI 3.0 layer for Python slaves (fmi2c/fmi3c_entry.c): instantiating model exchange or
 * scheduled execution returns NULL with one log line (if logging is on); each unsupported function logs one error
 * line naming the instance, the function and why, and returns fmi3Error. Included once, by a file that defines
 *   static fmi3Status unsupported(fmi3Instance instance, const char *fn, const char *why);
 *   static void early_log(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, const char *fmt, ...);
 *   static fmi3Status interval_set_by_fmu(fmi3Instance instance, const char *fn, const fmi3ValueReference vr[],
 *                                         size_t nvr);
 * (early_log: a log line before an instance exists; interval_set_by_fmu: the refusal of a clock interval or
 * shift set by the importer, which names the clock and its interval parameter).
 */
#ifndef SC_FMI3_UNSUPPORTED_H
#define SC_FMI3_UNSUPPORTED_H

/* other interfaces: co-simulation only */
fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    if (loggingOn) early_log(logMessage, instanceEnvironment, "%s: this FMU supports co-simulation only",
                             instanceName ? instanceName : "");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (loggingOn) early_log(logMessage, instanceEnvironment, "%s: this FMU supports co-simulation (with event "
                             "mode) only, not scheduled execution", instanceName ? instanceName : "");
    return NULL;
}

/* clocks: the FMU's intervals are its parameters (an importer does not set them), decimal (s) */
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)intervals;
    return interval_set_by_fmu(instance, "fmi3SetIntervalDecimal", vr, nvr);
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)counters;
    (void)resolutions;
    return interval_set_by_fmu(instance, "fmi3SetIntervalFraction", vr, nvr);
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)shifts;
    return interval_set_by_fmu(instance, "fmi3SetShiftDecimal", vr, nvr);
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)counters;
    (void)resolutions;
    return interval_set_by_fmu(instance, "fmi3SetShiftFraction", vr, nvr);
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier q[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    (void)q;
    return unsupported(instance, "fmi3GetIntervalFraction", "the clocks' intervals are decimal (a parameter, s): "
                       "fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", "the clocks' shifts are decimal: fmi3GetShiftDecimal");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates", "model exchange only");
}

/* derivatives and dependencies */
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr;
    (void)nvr;
    (void)orders;
    (void)values;
    (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder is 0");
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference;
    (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies", "the dependencies are in the "
                       "modelDescription's ModelStructure");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies", "the dependencies are in the modelDescription's "
                       "ModelStructure");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives is false");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives is false");
}

/* model exchange functions: not this FMU's interface */
#define ME_ONLY(NAME, ARGS, ...)                                                                       \
    fmi3Status NAME ARGS {                                                                             \
        __VA_ARGS__;                                                                                   \
        return unsupported(instance, #NAME, "model exchange only (this FMU is co-simulation)");        \
    }
ME_ONLY(fmi3EnterContinuousTimeMode, (fmi3Instance instance), (void)0)
ME_ONLY(fmi3CompletedIntegratorStep, (fmi3Instance instance, fmi3Boolean a, fmi3Boolean *b, fmi3Boolean *d),
        (void)a; (void)b; (void)d)
ME_ONLY(fmi3SetTime, (fmi3Instance instance, fmi3Float64 t), (void)t)
ME_ONLY(fmi3SetContinuousStates, (fmi3Instance instance, const fmi3Float64 x[], size_t n), (void)x; (void)n)
ME_ONLY(fmi3GetContinuousStateDerivatives, (fmi3Instance instance, fmi3Float64 x[], size_t n), (void)x; (void)n)
ME_ONLY(fmi3GetEventIndicators, (fmi3Instance instance, fmi3Float64 x[], size_t n), (void)x; (void)n)
ME_ONLY(fmi3GetContinuousStates, (fmi3Instance instance, fmi3Float64 x[], size_t n), (void)x; (void)n)
ME_ONLY(fmi3GetNominalsOfContinuousStates, (fmi3Instance instance, fmi3Float64 x[], size_t n), (void)x; (void)n)
ME_ONLY(fmi3GetNumberOfEventIndicators, (fmi3Instance instance, size_t *n), (void)n)
ME_ONLY(fmi3GetNumberOfContinuousStates, (fmi3Instance instance, size_t *n), (void)n)
ME_ONLY(fmi3ActivateModelPartition, (fmi3Instance instance, fmi3ValueReference k, fmi3Float64 t), (void)k; (void)t)

#endif
