/* FMI 3.0 functions the test FMUs do not offer (fmpy binds every fmi3* symbol): fmi3Error.
 * Compiled without the FMI headers: the arguments are ignored, so the signature does not matter. */
#define STUB(name) int name(void) { return 3; }
STUB(fmi3ActivateModelPartition) STUB(fmi3DeserializeFMUState)
STUB(fmi3EnterConfigurationMode) STUB(fmi3EnterStepMode) STUB(fmi3EvaluateDiscreteStates)
STUB(fmi3ExitConfigurationMode) STUB(fmi3FreeFMUState) STUB(fmi3GetAdjointDerivative) STUB(fmi3GetBinary)
STUB(fmi3GetClock) STUB(fmi3GetDirectionalDerivative) STUB(fmi3GetFMUState) STUB(fmi3GetIntervalDecimal)
STUB(fmi3GetIntervalFraction) STUB(fmi3GetNumberOfVariableDependencies) STUB(fmi3GetOutputDerivatives)
STUB(fmi3GetShiftDecimal) STUB(fmi3GetShiftFraction) STUB(fmi3GetVariableDependencies)
STUB(fmi3SerializeFMUState) STUB(fmi3SerializedFMUStateSize) STUB(fmi3SetBinary) STUB(fmi3SetClock)
STUB(fmi3SetFMUState) STUB(fmi3SetIntervalDecimal) STUB(fmi3SetIntervalFraction) STUB(fmi3SetShiftDecimal)
STUB(fmi3SetShiftFraction)
void *fmi3InstantiateScheduledExecution(void) { return 0; }
