/* The FMI 2.0 co-simulation library of twin's FMUs (twin.build_fmu, twin/fmu/build.py): a shim
 * in front of pythonfmu's export library, which answers fmi2SetRealInputDerivatives with an
 * error. The shim forwards every FMI 2.0 call to that library (PYTHONFMU_EXPORT, beside the
 * shim in the FMU's binaries/<platform>/) and implements fmi2SetRealInputDerivatives of order 1:
 * the derivative of the input with value reference vr goes to the Python slave by fmi2SetReal
 * at value reference vr + TWIN_DERIVATIVE_OFFSET (pythonfmu numbers its variables 0, 1, ...; the
 * slave, twin.fmu.slave.TwinSlave, takes those references as its inputs' slopes; they are no
 * variables of the model description; 2^30 stays below 2^31, as pythonfmu hands references to
 * Python as C ints). fmi2GetRealOutputDerivatives stays pythonfmu's (unsupported).
 *
 * The types are FMI 2.0's (fmi2TypesPlatform.h, fmi2FunctionTypes.h) declared here as far as the
 * shim needs them: it passes the others through as opaque pointers. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PYTHONFMU_EXPORT "libpythonfmu-export.so" /* twin/fmu/build.py: PYTHONFMU_EXPORT */
#define TWIN_DERIVATIVE_OFFSET 0x40000000u        /* twin/fmu/slave.py: DERIVATIVE_OFFSET */

#define EXPORT __attribute__((visibility("default")))

typedef void* fmi2Component;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef int fmi2Type;       /* enum fmi2Type */
typedef int fmi2StatusKind; /* enum fmi2StatusKind */

typedef struct {
    void (*logger)(void* environment, fmi2String instanceName, fmi2Status status, fmi2String category,
                   fmi2String message, ...);
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
    void (*stepFinished)(void*, fmi2Status);
    void* componentEnvironment;
} fmi2CallbackFunctions;

/* pythonfmu's functions, looked up once when the shim is loaded */
static struct {
    fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions*,
                                 fmi2Boolean, fmi2Boolean);
    void (*FreeInstance)(fmi2Component);
    fmi2Status (*SetDebugLogging)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
    fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*EnterInitializationMode)(fmi2Component);
    fmi2Status (*ExitInitializationMode)(fmi2Component);
    fmi2Status (*Terminate)(fmi2Component);
    fmi2Status (*Reset)(fmi2Component);
    fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*GetInteger)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
    fmi2Status (*GetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
    fmi2Status (*GetString)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
    fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]);
    fmi2Status (*SetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]);
    fmi2Status (*SetString)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]);
    fmi2Status (*GetFMUstate)(fmi2Component, fmi2FMUstate*);
    fmi2Status (*SetFMUstate)(fmi2Component, fmi2FMUstate);
    fmi2Status (*FreeFMUstate)(fmi2Component, fmi2FMUstate*);
    fmi2Status (*SerializedFMUstateSize)(fmi2Component, fmi2FMUstate, size_t*);
    fmi2Status (*SerializeFMUstate)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
    fmi2Status (*DeSerializeFMUstate)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate*);
    fmi2Status (*GetDirectionalDerivative)(fmi2Component, const fmi2ValueReference[], size_t,
                                           const fmi2ValueReference[], size_t, const fmi2Real[], fmi2Real[]);
    fmi2Status (*GetRealOutputDerivatives)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[],
                                           fmi2Real[]);
    fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*CancelStep)(fmi2Component);
    fmi2Status (*GetStatus)(fmi2Component, fmi2StatusKind, fmi2Status*);
    fmi2Status (*GetRealStatus)(fmi2Component, fmi2StatusKind, fmi2Real*);
    fmi2Status (*GetIntegerStatus)(fmi2Component, fmi2StatusKind, fmi2Integer*);
    fmi2Status (*GetBooleanStatus)(fmi2Component, fmi2StatusKind, fmi2Boolean*);
    fmi2Status (*GetStringStatus)(fmi2Component, fmi2StatusKind, fmi2String*);
} api;

static char load_error[8192]; /* why pythonfmu's library is not there, empty when it is */

#define LOOK_UP(handle, name)                                                                         \
    if (!(*(void**)&api.name = dlsym(handle, "fmi2" #name))) {                                        \
        snprintf(load_error, sizeof load_error, "twin's FMU shim: %s has no fmi2" #name, PYTHONFMU_EXPORT); \
        return;                                                                                       \
    }

__attribute__((constructor)) static void load_pythonfmu(void)
{
    Dl_info self;
    if (!dladdr((void*)&load_pythonfmu, &self) || !self.dli_fname) {
        snprintf(load_error, sizeof load_error, "twin's FMU shim: dladdr found no file for the shim");
        return;
    }
    const char* slash = strrchr(self.dli_fname, '/');
    size_t folder = slash ? (size_t)(slash - self.dli_fname) + 1 : 0;
    char path[4096];
    if (folder + sizeof PYTHONFMU_EXPORT > sizeof path) {
        snprintf(load_error, sizeof load_error, "twin's FMU shim: its folder's path is too long");
        return;
    }
    memcpy(path, self.dli_fname, folder);
    memcpy(path + folder, PYTHONFMU_EXPORT, sizeof PYTHONFMU_EXPORT);
    void* handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        snprintf(load_error, sizeof load_error, "twin's FMU shim: cannot load %s: %s", path, dlerror());
        return;
    }
    LOOK_UP(handle, Instantiate)
    LOOK_UP(handle, FreeInstance) LOOK_UP(handle, SetDebugLogging) LOOK_UP(handle, SetupExperiment)
    LOOK_UP(handle, EnterInitializationMode) LOOK_UP(handle, ExitInitializationMode) LOOK_UP(handle, Terminate)
    LOOK_UP(handle, Reset) LOOK_UP(handle, GetReal) LOOK_UP(handle, GetInteger) LOOK_UP(handle, GetBoolean)
    LOOK_UP(handle, GetString) LOOK_UP(handle, SetReal) LOOK_UP(handle, SetInteger) LOOK_UP(handle, SetBoolean)
    LOOK_UP(handle, SetString) LOOK_UP(handle, GetFMUstate) LOOK_UP(handle, SetFMUstate)
    LOOK_UP(handle, FreeFMUstate) LOOK_UP(handle, SerializedFMUstateSize) LOOK_UP(handle, SerializeFMUstate)
    LOOK_UP(handle, DeSerializeFMUstate) LOOK_UP(handle, GetDirectionalDerivative)
    LOOK_UP(handle, GetRealOutputDerivatives) LOOK_UP(handle, DoStep) LOOK_UP(handle, CancelStep)
    LOOK_UP(handle, GetStatus) LOOK_UP(handle, GetRealStatus) LOOK_UP(handle, GetIntegerStatus)
    LOOK_UP(handle, GetBooleanStatus) LOOK_UP(handle, GetStringStatus)
}

/* The shim's instance: pythonfmu's, and what the shim needs to log. */
typedef struct {
    fmi2Component inner;
    const fmi2CallbackFunctions* callbacks;
    char* name;
} Shim;

#define INNER(c) (((Shim*)(c))->inner)

static void log_error(const fmi2CallbackFunctions* callbacks, fmi2String name, const char* message)
{
    if (callbacks && callbacks->logger)
        callbacks->logger(callbacks->componentEnvironment, name, fmi2Error, "logStatusError", "%s", message);
}

/* FMI 2.0's own values, answered without pythonfmu: a master asks them before it instantiates */
EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (load_error[0]) {
        log_error(functions, instanceName, load_error);
        return NULL;
    }
    Shim* shim = calloc(1, sizeof *shim);
    if (!shim || !(shim->name = strdup(instanceName ? instanceName : ""))) {
        free(shim);
        log_error(functions, instanceName, "twin's FMU shim: out of memory");
        return NULL;
    }
    shim->callbacks = functions;
    shim->inner = api.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, visible, loggingOn);
    if (!shim->inner) {
        free(shim->name);
        free(shim);
        return NULL;
    }
    return shim;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    if (!c)
        return;
    api.FreeInstance(INNER(c));
    free(((Shim*)c)->name);
    free(c);
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[])
{
    Shim* shim = c;
    for (size_t i = 0; i < nvr; ++i) {
        if (order[i] != 1 || vr[i] >= TWIN_DERIVATIVE_OFFSET) {
            char message[160];
            snprintf(message, sizeof message,
                     "fmi2SetRealInputDerivatives: value reference %u, order %d: the FMU takes first derivatives "
                     "(order 1) of its inputs only", vr[i], order[i]);
            log_error(shim->callbacks, shim->name, message);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; ++i) {
        fmi2ValueReference slope = vr[i] + TWIN_DERIVATIVE_OFFSET;
        fmi2Status status = api.SetReal(shim->inner, &slope, 1, &value[i]);
        if (status != fmi2OK)
            return status;
    }
    return fmi2OK;
}

/* Everything else goes to pythonfmu as it is. */
#define FORWARD(name, params, args) \
    EXPORT fmi2Status fmi2##name params { return api.name args; }

FORWARD(SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]),
        (INNER(c), on, n, categories))
FORWARD(SetupExperiment, (fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                          fmi2Boolean stopTimeDefined, fmi2Real stopTime),
        (INNER(c), toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime))
FORWARD(EnterInitializationMode, (fmi2Component c), (INNER(c)))
FORWARD(ExitInitializationMode, (fmi2Component c), (INNER(c)))
FORWARD(Terminate, (fmi2Component c), (INNER(c)))
FORWARD(Reset, (fmi2Component c), (INNER(c)))
FORWARD(GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (INNER(c), vr, n, v))
FORWARD(GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (INNER(c), vr, n, v))
FORWARD(GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (INNER(c), vr, n, v))
FORWARD(GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (INNER(c), vr, n, v))
FORWARD(SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (INNER(c), vr, n, v))
FORWARD(SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]),
        (INNER(c), vr, n, v))
FORWARD(SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]),
        (INNER(c), vr, n, v))
FORWARD(SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]),
        (INNER(c), vr, n, v))
FORWARD(GetFMUstate, (fmi2Component c, fmi2FMUstate* state), (INNER(c), state))
FORWARD(SetFMUstate, (fmi2Component c, fmi2FMUstate state), (INNER(c), state))
FORWARD(FreeFMUstate, (fmi2Component c, fmi2FMUstate* state), (INNER(c), state))
FORWARD(SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate state, size_t* size), (INNER(c), state, size))
FORWARD(SerializeFMUstate, (fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size),
        (INNER(c), state, bytes, size))
FORWARD(DeSerializeFMUstate, (fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate* state),
        (INNER(c), bytes, size, state))
FORWARD(GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference unknowns[], size_t n_unknowns,
                                   const fmi2ValueReference knowns[], size_t n_knowns, const fmi2Real seed[],
                                   fmi2Real sensitivity[]),
        (INNER(c), unknowns, n_unknowns, knowns, n_knowns, seed, sensitivity))
FORWARD(GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                   const fmi2Integer order[], fmi2Real v[]),
        (INNER(c), vr, n, order, v))
FORWARD(DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint),
        (INNER(c), t, h, noSetFMUStatePriorToCurrentPoint))
FORWARD(CancelStep, (fmi2Component c), (INNER(c)))
FORWARD(GetStatus, (fmi2Component c, fmi2StatusKind s, fmi2Status* v), (INNER(c), s, v))
FORWARD(GetRealStatus, (fmi2Component c, fmi2StatusKind s, fmi2Real* v), (INNER(c), s, v))
FORWARD(GetIntegerStatus, (fmi2Component c, fmi2StatusKind s, fmi2Integer* v), (INNER(c), s, v))
FORWARD(GetBooleanStatus, (fmi2Component c, fmi2StatusKind s, fmi2Boolean* v), (INNER(c), s, v))
FORWARD(GetStringStatus, (fmi2Component c, fmi2StatusKind s, fmi2String* v), (INNER(c), s, v))
