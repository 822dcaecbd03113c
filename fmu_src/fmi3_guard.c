/* The FMI 3.0 FMU's binary: a thin FMI 3.0 layer (co-simulation and model exchange) in front of
   pythonfmu3 0.3.4's binary (wcr/fmi/build.py: add_fmi3_guard builds it; wcr/stack_defects.py:
   fmi3_guard lists the defects P1-P14 it answers, each measured with tests/fmi3_probe.c; P15
   and P16 are answered in Python, next to it).

   The build renames pythonfmu3's binary to <modelIdentifier>_pythonfmu.so next to this one,
   which is <modelIdentifier>.so; it is loaded RTLD_LOCAL from this library's own folder at the
   first instantiation and unloaded with this library. Every FMI 3.0 function is exported here;
   those the FMU implements are forwarded after the checks pythonfmu3 lacks, the others are
   refused here (pythonfmu3's throw a C++ exception through C: the host aborts, P3).

   * Handles: an instance or FMU state handed to the master is a number, not an address: each
     one is new (a 64-bit counter, never re-used) and looked up in a table at every call, so a
     handle of a freed instance or state, NULL or garbage finds nothing (fmi3Error, nothing
     touched) (P1, P2, P8).
   * State machine: each instance's FMI 3.0 state is kept here (Instantiated, Initialization,
     Event, ContinuousTime, Step, Terminated) and a call not allowed in it is refused with
     fmi3Error naming both (P5); a fmi3Fatal of pythonfmu3 (it has already released the slave's
     Python objects then, P4) locks the instance: every later call but fmi3FreeInstance is
     refused, and pythonfmu3's instance is not freed a second time.
   * Statuses: the slave's Python reports a refusal of the current call (wcr_guard_refuse, found
     by the slave with an RTLD_NOLOAD lookup of this library: stack_defects.fmi3_guard), so a
     refused setter, initialisation or FMU-state call returns fmi3Error at that call (P6). The
     status is kept in the call's own frame on its thread's stack.
   * Instantiation: the instantiationToken must be the modelDescription.xml's (P7); NULL or
     non-UTF-8 instance names (P9), a resource path that is no FMU's resources folder (P10: it
     left the GIL taken and the host hung at exit), or that pythonfmu3 would misread ("%20",
     "file://" inside), scheduled execution, event mode or intermediate variables in
     co-simulation are refused (NULL) with a message. A file URI is accepted and decoded.
   * FMU states: a state passed to fmi3GetFMUState for re-use is re-used (P11: pythonfmu3 leaked
     it), fmi3FreeFMUState sets it to NULL, fmi3SerializeFMUState writes exactly the state's
     bytes and refuses a smaller or NULL buffer (P12: pythonfmu3 copied `size` bytes out of a
     shorter Python object and wrote through NULL).
   * Arguments: NULL arrays with n > 0, nValues other than the variables' elements (every variable
     is a scalar but an FMU's one Float64 array, WCR_ARRAY_VR of WCR_ARRAY_SIZE elements: the guide's),
     nContinuousStates or nEventIndicators other than the FMU's, NULL or non-UTF-8 strings (P13)
     are refused with fmi3Error before anything is forwarded. The output flags of fmi3DoStep
     and fmi3UpdateDiscreteStates are always written (P14: pythonfmu3 left some as the host
     passed them).
   * Logging: logMessage may be NULL (P9: pythonfmu3 called it anyway). Errors and warnings reach
     the master's logger whether or not logging is on, other messages only with logging on (and
     of the categories the master named). Text is passed verbatim (FMI 3.0's logger takes no
     format) and always valid UTF-8: the master's own bad bytes quoted as \xNN.

   The handle table, the path of pythonfmu3's binary and the UTF-8 checks are fmu_src/guard_common.h,
   shared with fmu_src/fmi2_guard.c; everything that knows FMI 3.0 or a defect of pythonfmu3 is here,
   so that each guard can be changed or dropped on its own.
   When pythonfmu3 is fixed, the build step can be dropped: the FMU works without this file. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define GUARD_HANDLE_BASE 0x57330000u   /* the first handle handed out (guard_common.h) */
#ifndef WCR_MAX_STATE_BYTES
#error "compile with -DWCR_MAX_STATE_BYTES=<wcr.fmi.state_format.MAX_BYTES> (wcr/fmi/build.py, guard_defines)"
#endif
#include "guard_common.h"

#define INSTANCE_MAGIC 0x57435233u   /* live instance */
#define STATE_MAGIC 0x57435333u      /* live FMU state */
#define MAX_CATEGORIES 16

/* --- pythonfmu3's binary ------------------------------------------------------------------ */

static struct {
    void *handle;
    fmi3InstantiateModelExchangeTYPE *InstantiateModelExchange;
    fmi3InstantiateCoSimulationTYPE *InstantiateCoSimulation;
    fmi3FreeInstanceTYPE *FreeInstance;
    fmi3SetDebugLoggingTYPE *SetDebugLogging;
    fmi3EnterInitializationModeTYPE *EnterInitializationMode;
    fmi3ExitInitializationModeTYPE *ExitInitializationMode;
    fmi3TerminateTYPE *Terminate;
    fmi3ResetTYPE *Reset;
    fmi3GetFloat64TYPE *GetFloat64;
    fmi3GetInt32TYPE *GetInt32;
    fmi3SetInt32TYPE *SetInt32;
    fmi3GetBooleanTYPE *GetBoolean;
    fmi3GetStringTYPE *GetString;
    fmi3SetFloat64TYPE *SetFloat64;
    fmi3SetBooleanTYPE *SetBoolean;
    fmi3SetStringTYPE *SetString;
    fmi3GetFMUStateTYPE *GetFMUState;
    fmi3SetFMUStateTYPE *SetFMUState;
    fmi3FreeFMUStateTYPE *FreeFMUState;
    fmi3SerializedFMUStateSizeTYPE *SerializedFMUStateSize;
    fmi3SerializeFMUStateTYPE *SerializeFMUState;
    fmi3DeserializeFMUStateTYPE *DeserializeFMUState;
    fmi3UpdateDiscreteStatesTYPE *UpdateDiscreteStates;
    fmi3SetTimeTYPE *SetTime;
    fmi3SetContinuousStatesTYPE *SetContinuousStates;
    fmi3GetContinuousStateDerivativesTYPE *GetContinuousStateDerivatives;
    fmi3GetEventIndicatorsTYPE *GetEventIndicators;
    fmi3GetContinuousStatesTYPE *GetContinuousStates;
    fmi3GetNominalsOfContinuousStatesTYPE *GetNominalsOfContinuousStates;
    fmi3GetNumberOfEventIndicatorsTYPE *GetNumberOfEventIndicators;
    fmi3GetNumberOfContinuousStatesTYPE *GetNumberOfContinuousStates;
    fmi3DoStepTYPE *DoStep;
} inner;

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;

/* Load pythonfmu3's binary (<this library's name>_pythonfmu.so in this library's folder); on
   failure, a message in `why`. Called with `lock` held. */
static int load_inner(char *why, size_t size) {
    if (inner.handle) return 1;
    char path[PATH_MAX + 32];
    if (!inner_binary_path(path, sizeof path, why, size)) return 0;
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        snprintf(why, size, "cannot load pythonfmu3's binary: %s", dlerror());
        return 0;
    }
#define SYM(name)                                                                          \
    inner.name = (fmi3##name##TYPE *)dlsym(h, "fmi3" #name);                               \
    if (!inner.name) {                                                                     \
        snprintf(why, size, "pythonfmu3's binary %s has no fmi3" #name, path);             \
        dlclose(h);                                                                        \
        return 0;                                                                          \
    }
    SYM(InstantiateModelExchange) SYM(InstantiateCoSimulation) SYM(FreeInstance)
    SYM(SetDebugLogging) SYM(EnterInitializationMode) SYM(ExitInitializationMode) SYM(Terminate)
    SYM(Reset) SYM(GetFloat64) SYM(GetBoolean) SYM(GetString) SYM(SetFloat64) SYM(SetBoolean)
    SYM(SetString) SYM(GetFMUState) SYM(SetFMUState) SYM(FreeFMUState) SYM(SerializedFMUStateSize)
    SYM(SerializeFMUState) SYM(DeserializeFMUState) SYM(UpdateDiscreteStates) SYM(SetTime)
    SYM(SetContinuousStates) SYM(GetContinuousStateDerivatives) SYM(GetEventIndicators)
    SYM(GetContinuousStates) SYM(GetNominalsOfContinuousStates) SYM(GetNumberOfEventIndicators)
    SYM(GetNumberOfContinuousStates) SYM(DoStep)
#ifdef WCR_INT32
    SYM(GetInt32) SYM(SetInt32)
#endif
#undef SYM
    inner.handle = h;
    return 1;
}

/* Unloaded with this library (glibc keeps every object mapped while the finalisers at exit run). */
__attribute__((destructor)) static void unload_inner(void) {
    if (inner.handle) dlclose(inner.handle);
    inner.handle = NULL;
}

/* --- instances and states ---------------------------------------------------------------- */

/* FMI 3.0 states of an instance (bits, so that a call's allowed states are one mask) */
enum {
    INSTANTIATED = 1 << 0, INITIALIZATION = 1 << 1, EVENT = 1 << 2, CONTINUOUS = 1 << 3,
    STEP = 1 << 4, TERMINATED = 1 << 5,
};
#define ANY_STATE (INSTANTIATED | INITIALIZATION | EVENT | CONTINUOUS | STEP | TERMINATED)

typedef struct guard_instance {
    unsigned magic;
    fmi3Instance inner;
    int model_exchange;                   /* 1: model exchange, 0: co-simulation */
    int state;                            /* one of the FMI 3.0 states above */
    int broken;                           /* pythonfmu3 returned fmi3Fatal: locked */
    fmi3InstanceEnvironment environment;  /* the master's */
    fmi3LogMessageCallback log_message;   /* the master's (may be NULL) */
    char *name;
    int logging_on;
    size_t n_categories;
    char *categories[MAX_CATEGORIES];
    size_t n_states, n_indicators;        /* the FMU's numbers (model exchange) */
    uintptr_t handle;                     /* the master's handle of it (0 while not live) */
    int errors_logged;
    struct guard_instance *next_free;
} guard_instance;

typedef struct guard_state {
    unsigned magic;
    uintptr_t handle;
    uintptr_t owner;                      /* its instance's handle */
    int machine;                          /* the instance's FMI 3.0 state when it was got (0: unknown,
                                             a deserialized state) */
    fmi3FMUState inner;
} guard_state;

/* Instances are never returned to malloc: pythonfmu3 may call the logger of a freed instance,
   whose environment is the instance; they are reused. */
static guard_instance *free_instances = NULL;

static guard_instance *live_instance(fmi3Instance c) {
    pthread_mutex_lock(&lock);
    guard_instance *inst = live_find(c);
    if (inst && inst->magic != INSTANCE_MAGIC) inst = NULL;
    pthread_mutex_unlock(&lock);
    return inst;
}

static guard_state *live_state(guard_instance *inst, fmi3FMUState state) {
    pthread_mutex_lock(&lock);
    guard_state *s = live_find(state);
    if (s && (s->magic != STATE_MAGIC || s->owner != inst->handle)) s = NULL;
    pthread_mutex_unlock(&lock);
    return s;
}

/* --- text ---------------------------------------------------------------------------------- */

/* Log `text` verbatim (valid UTF-8: bad bytes as \xNN) through the master's logger, if any. */
static void log_to(fmi3LogMessageCallback log_message, fmi3InstanceEnvironment environment,
                   fmi3Status status, const char *category, const char *text) {
    if (!log_message) return;
    char *valid = NULL;
    if (utf8_error(text) >= 0) {
        valid = sanitized(text);
        if (!valid) return;
        text = valid;
    }
    if (!category) {
        category = status == fmi3OK ? "logStatusOK" : status == fmi3Warning ? "logStatusWarning"
                 : status == fmi3Discard ? "logStatusDiscard" : status == fmi3Error ? "logStatusError"
                 : "logStatusFatal";
    }
    log_message(environment, status, category, text);
    free(valid);
}

/* Errors and warnings always; other messages only with logging on (and, if the master named
   categories, of those). */
static void guard_log(guard_instance *inst, fmi3Status status, const char *category, const char *text) {
    if (status == fmi3OK) {
        if (!inst->logging_on) return;
        if (inst->n_categories) {
            size_t i;
            for (i = 0; i < inst->n_categories; i++)
                if (category && strcmp(category, inst->categories[i]) == 0) break;
            if (i == inst->n_categories) return;
        }
    }
    if (status >= fmi3Error) inst->errors_logged++;
    log_to(inst->log_message, inst->environment, status, category, text);
}

static void guard_logf(guard_instance *inst, fmi3Status status, const char *format, ...) {
    char text[1024];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    guard_log(inst, status, NULL, text);
}

/* The logger pythonfmu3 calls (its instance environment is our instance). */
static void inner_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                         fmi3String message) {
    guard_instance *inst = (guard_instance *)env;
    if (!inst || inst->magic != INSTANCE_MAGIC || !message) return;
    guard_log(inst, status, category && *category ? category : NULL, message);
}

/* --- the current call, and what the slave reports of it --------------------------------- */

typedef struct call_frame {
    guard_instance *inst;
    fmi3Status status;                    /* raised by wcr_guard_refuse during the call */
} call_frame;

static __thread call_frame *current = NULL;

static fmi3Status worst(fmi3Status a, fmi3Status b) { return a > b ? a : b; }

/* Called by the slave's Python when it refuses the current call: that call then returns
   `status` (fmi3Warning, fmi3Discard or fmi3Error) or worse, and `message` is logged. Returns 1
   if there is a current call on this thread (this library forwarded it), else 0. */
__attribute__((visibility("default"))) int wcr_guard_refuse(int status, const char *message) {
    call_frame *call = current;
    if (!call || status < fmi3Warning || status > fmi3Error) return 0;
    call->status = worst(call->status, (fmi3Status)status);
    guard_log(call->inst, status == fmi3Warning ? fmi3Warning : fmi3Error, NULL, message ? message : "");
    return 1;
}

/* The slave's report of the phase it restored with an FMU state (fmi3SetFMUState of a
   deserialized state, whose FMI 3.0 state the guard cannot know): 1 instantiated, 2
   initialisation, 3 running (Step Mode in co-simulation; in model exchange Event Mode unless
   the instance is in Event or Continuous-Time Mode), 4 terminated. Returns 1 if there is a
   current call on this thread, else 0. */
__attribute__((visibility("default"))) int wcr_guard_phase(int phase) {
    call_frame *call = current;
    if (!call) return 0;
    guard_instance *inst = call->inst;
    switch (phase) {
    case 1: inst->state = INSTANTIATED; break;
    case 2: inst->state = INITIALIZATION; break;
    case 3:
        if (!inst->model_exchange) inst->state = STEP;
        else if (!(inst->state & (EVENT | CONTINUOUS))) inst->state = EVENT;
        break;
    case 4: inst->state = TERMINATED; break;
    default: break;
    }
    return 1;
}

static const char *state_name(int state) {
    switch (state) {
    case INSTANTIATED: return "Instantiated";
    case INITIALIZATION: return "Initialization Mode";
    case EVENT: return "Event Mode";
    case CONTINUOUS: return "Continuous-Time Mode";
    case STEP: return "Step Mode";
    case TERMINATED: return "Terminated";
    default: return "?";
    }
}

/* BEGIN(name, allowed states): the live instance, not locked by a fatal error, in a state
   where the call is allowed; else fmi3Error (logged where there is an instance). */
#define BEGIN(call, allowed)                                                              \
    guard_instance *inst = live_instance(c);                                              \
    if (!inst) return fmi3Error;                                                          \
    if (inst->broken) {                                                                   \
        guard_logf(inst, fmi3Error, call " refused: an earlier call of this instance failed " \
                   "fatally in pythonfmu3 (its Python objects are released): only "      \
                   "fmi3FreeInstance can be called");                                     \
        return fmi3Error;                                                                 \
    }                                                                                     \
    if (!(inst->state & (allowed))) {                                                     \
        guard_logf(inst, fmi3Error, call " refused: not allowed in %s (FMI 3.0's state "   \
                   "machine)%s", state_name(inst->state),                                 \
                   inst->model_exchange ? " of a model-exchange instance" : " of a co-simulation instance"); \
        return fmi3Error;                                                                 \
    }                                                                                     \
    call_frame frame = {inst, fmi3OK};                                                    \
    call_frame *previous = current;                                                       \
    current = &frame;

/* the forwarded call's status, or worse if the slave refused it; a fmi3Fatal locks the instance */
#define END(forwarded)                                                                    \
    ({ fmi3Status status_ = (forwarded); current = previous;                              \
       if (status_ == fmi3Fatal) inst->broken = 1;                                        \
       worst(status_, frame.status); })

#define NEED(condition, ...)                                                              \
    if (!(condition)) {                                                                   \
        guard_logf(inst, fmi3Error, __VA_ARGS__);                                         \
        current = previous;                                                               \
        return fmi3Error;                                                                 \
    }

/* Calls of a kind this FMU does not have: refused with a message (pythonfmu3's threw). */
#define REFUSE(call, allowed, why)                                                        \
    BEGIN(call, allowed)                                                                  \
    NEED(0, call " refused: " why)                                                        \
    return fmi3Error;

/* --- FMI 3.0: instances ------------------------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

/* The resources folder `location` names (a path, as FMI 3.0 passes it, or a file URI, as some
   hosts do), in `out` with one trailing '/'; 0 and a message if it cannot be this FMU's. */
static int resource_path(const char *location, char *out, size_t size, char *why, size_t why_size) {
    const char *p = location;
    int uri = strncmp(p, "file:", 5) == 0;
    if (uri) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0) p += 9;
            else if (*p != '/') {
                snprintf(why, why_size, "the resource location %s names another host", location);
                return 0;
            }
        }
    }
    if (*p != '/') {
        snprintf(why, why_size, "the resource path %s is not absolute", location);
        return 0;
    }
    size_t k = 0;
    for (; *p; p++) {
        unsigned char ch = (unsigned char)*p;
        if (uri && ch == '%') {
            unsigned v;
            if (!p[1] || !p[2] || !strchr("0123456789abcdefABCDEF", p[1]) ||
                !strchr("0123456789abcdefABCDEF", p[2]) || sscanf(p + 1, "%2x", &v) != 1 || v == 0) {
                snprintf(why, why_size, "the resource URI %s has a '%%' not followed by two "
                         "hexadecimal digits (or encodes a NUL byte)", location);
                return 0;
            }
            ch = (unsigned char)v;
            p += 2;
        }
        if (k + 2 >= size) {
            snprintf(why, why_size, "the resource path is longer than %zu bytes", size);
            return 0;
        }
        out[k++] = (char)ch;
    }
    while (k > 1 && out[k - 1] == '/') k--;
    out[k++] = '/';
    out[k] = 0;
    if (utf8_error(out) >= 0) {
        snprintf(why, why_size, "the resource path (from %s) is not valid UTF-8", location);
        return 0;
    }
    if (strstr(out, "%20") || strstr(out, "file://")) {
        snprintf(why, why_size, "the resource path %s contains \"%%20\" or \"file://\", which "
                 "pythonfmu3 0.3.4 would rewrite: unpack the FMU into another folder", out);
        return 0;
    }
    /* pythonfmu3 left the GIL taken (the host hung at exit) for a folder without the slave
       module's name in it or without that module */
    char file[PATH_MAX + 300];
    snprintf(file, sizeof file, "%sslavemodule.txt", out);
    FILE *module = fopen(file, "rb");
    if (!module) {
        snprintf(why, why_size, "the resource path %s is not this FMU's resources folder (%s cannot "
                 "be read)", out, file);
        return 0;
    }
    char name[256] = "";
    int named = fgets(name, sizeof name, module) != NULL;
    fclose(module);
    name[strcspn(name, "\r\n")] = 0;
    named = named && name[0] && strspn(name, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                             "0123456789_") == strlen(name);
    snprintf(file, sizeof file, "%s%s.py", out, name);
    FILE *script = named ? fopen(file, "rb") : NULL;
    if (!script) {
        snprintf(why, why_size, "the resource folder %s is not this FMU's (its slavemodule.txt "
                 "names no slave module whose .py file is in it)", out);
        return 0;
    }
    fclose(script);
    return 1;
}

static fmi3Instance instantiate(int model_exchange, fmi3String instanceName, fmi3String token,
                                fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage) {
    char why[PATH_MAX + 600], text[PATH_MAX + 700];
    const char *call = model_exchange ? "fmi3InstantiateModelExchange" : "fmi3InstantiateCoSimulation";
    if (!instanceName) {
        snprintf(text, sizeof text, "%s refused: the instance name is NULL", call);
        log_to(logMessage, environment, fmi3Error, NULL, text);
        return NULL;
    }
    long bad = utf8_error(instanceName);
    if (bad >= 0) {
        char *shown = sanitized(instanceName);
        snprintf(text, sizeof text, "%s refused: the instance name \"%s\" is not valid UTF-8 (byte "
                 "0x%02x at offset %ld)", call, shown ? shown : "?", (unsigned char)instanceName[bad], bad);
        log_to(logMessage, environment, fmi3Error, NULL, text);
        free(shown);
        return NULL;
    }
    if (!resourcePath) {
        snprintf(text, sizeof text, "%s refused: the resource path is NULL (this FMU needs its "
                 "resources)", call);
        log_to(logMessage, environment, fmi3Error, NULL, text);
        return NULL;
    }
    char path[PATH_MAX];
    if (!resource_path(resourcePath, path, sizeof path, why, sizeof why)) {
        snprintf(text, sizeof text, "%s refused: %s", call, why);
        log_to(logMessage, environment, fmi3Error, NULL, text);
        return NULL;
    }
    char expected[256];
    if (model_attribute(path, "instantiationToken", expected, sizeof expected) && (!token || strcmp(token, expected) != 0)) {
        char *shown = token ? sanitized(token) : NULL;
        snprintf(text, sizeof text, "%s refused: instantiationToken %s%s%s is not this FMU's \"%s\" "
                 "(its modelDescription.xml): the master read another FMU's model description", call,
                 token ? "\"" : "", token ? (shown ? shown : "?") : "NULL", token ? "\"" : "", expected);
        free(shown);
        log_to(logMessage, environment, fmi3Error, NULL, text);
        return NULL;
    }

    pthread_mutex_lock(&lock);
    int loaded = load_inner(why, sizeof why);
    guard_instance *inst = NULL;
    if (loaded) {
        inst = free_instances;
        if (inst) free_instances = inst->next_free;
        else inst = malloc(sizeof *inst);
    }
    pthread_mutex_unlock(&lock);
    if (!loaded || !inst) {
        snprintf(text, sizeof text, "%s failed: %s", call, loaded ? "out of memory" : why);
        log_to(logMessage, environment, fmi3Error, NULL, text);
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    inst->name = strdup(instanceName);
    inst->environment = environment;
    inst->log_message = logMessage;
    inst->logging_on = loggingOn != fmi3False;
    inst->model_exchange = model_exchange;
    inst->state = INSTANTIATED;
    inst->magic = INSTANCE_MAGIC;

    call_frame frame = {inst, fmi3OK}, *previous = current;
    current = &frame;
    /* pythonfmu3 logs only with logging on: it always gets it on, and guard_log filters */
    if (model_exchange)
        inst->inner = inner.InstantiateModelExchange(inst->name, token, path, visible, fmi3True, inst,
                                                     inner_logger);
    else
        inst->inner = inner.InstantiateCoSimulation(inst->name, token, path, visible, fmi3True, fmi3False,
                                                    fmi3False, NULL, 0, inst, inner_logger, NULL);
    fmi3Status counted = fmi3OK;
    if (inst->inner) {
        counted = worst(inner.GetNumberOfContinuousStates(inst->inner, &inst->n_states),
                        inner.GetNumberOfEventIndicators(inst->inner, &inst->n_indicators));
    }
    current = previous;

    pthread_mutex_lock(&lock);
    int registered = inst->inner && counted == fmi3OK && frame.status <= fmi3Warning && inst->name &&
                     (inst->handle = live_add(inst)) != 0;
    pthread_mutex_unlock(&lock);
    if (!registered) {
        if (inst->inner) {
            if (counted == fmi3OK && frame.status <= fmi3Warning)
                log_to(logMessage, environment, fmi3Error, NULL, "instantiation failed: out of memory");
            if (counted != fmi3Fatal) inner.FreeInstance(inst->inner);
        } else if (!inst->errors_logged) {
            snprintf(text, sizeof text, "%s failed: pythonfmu3 could not make the Python slave (and "
                     "said nothing)", call);
            log_to(logMessage, environment, fmi3Error, NULL, text);
        }
        inst->magic = 0;
        free(inst->name);
        pthread_mutex_lock(&lock);
        inst->next_free = free_instances;
        free_instances = inst;
        pthread_mutex_unlock(&lock);
        return NULL;
    }
    return (fmi3Instance)inst->handle;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    return instantiate(1, instanceName, instantiationToken, resourcePath, visible, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    if (eventModeUsed || nRequiredIntermediateVariables) {
        log_to(logMessage, instanceEnvironment, fmi3Error, NULL, eventModeUsed ?
               "fmi3InstantiateCoSimulation refused: this FMU has no event mode in co-simulation "
               "(hasEventMode is false): eventModeUsed must be false" :
               "fmi3InstantiateCoSimulation refused: this FMU provides no intermediate variables "
               "(providesIntermediateUpdate is false)");
        return NULL;
    }
    return instantiate(0, instanceName, instantiationToken, resourcePath, visible, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    log_to(logMessage, instanceEnvironment, fmi3Error, NULL, "fmi3InstantiateScheduledExecution "
           "refused: this FMU supports model exchange and co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    pthread_mutex_lock(&lock);
    guard_instance *inst = live_find(c);
    if (inst && inst->magic == INSTANCE_MAGIC) live_remove(inst->handle);
    else inst = NULL;
    pthread_mutex_unlock(&lock);
    if (!inst) return;
    call_frame frame = {inst, fmi3OK}, *previous = current;
    current = &frame;
    for (;;) {                            /* the states the master did not free */
        guard_state *left = NULL;
        pthread_mutex_lock(&lock);
        for (size_t i = 0; i < live_capacity && !left; i++) {
            guard_state *s = live[i].handle > TOMBSTONE ? (guard_state *)live[i].object : NULL;
            if (s && s->magic == STATE_MAGIC && s->owner == inst->handle) left = s;
        }
        if (left) {
            live_remove(left->handle);
            left->magic = 0;
        }
        pthread_mutex_unlock(&lock);
        if (!left) break;
        if (!inst->broken) inner.FreeFMUState(inst->inner, &left->inner);
        free(left);
    }
    /* after a fmi3Fatal pythonfmu3 has released the slave's Python objects already: freeing its
       instance would release them again (a crash later), so it is left as it is */
    if (!inst->broken) inner.FreeInstance(inst->inner);
    current = previous;
    pthread_mutex_lock(&lock);
    inst->magic = 0;
    inst->handle = 0;
    free(inst->name);
    inst->name = NULL;
    for (size_t i = 0; i < inst->n_categories; i++) free(inst->categories[i]);
    inst->n_categories = 0;
    inst->next_free = free_instances;
    free_instances = inst;
    pthread_mutex_unlock(&lock);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN("fmi3SetDebugLogging", ANY_STATE)
    NEED(nCategories == 0 || categories, "fmi3SetDebugLogging refused: %zu categories but no array",
         nCategories)
    for (size_t i = 0; i < nCategories; i++) {
        NEED(categories[i], "fmi3SetDebugLogging refused: category %zu is NULL", i)
    }
    for (size_t i = 0; i < inst->n_categories; i++) free(inst->categories[i]);
    inst->n_categories = 0;
    for (size_t i = 0; i < nCategories && i < MAX_CATEGORIES; i++)
        inst->categories[inst->n_categories++] = strdup(categories[i]);
    inst->logging_on = loggingOn != fmi3False;
    current = previous;
    return fmi3OK;
}

/* --- modes --------------------------------------------------------------------------------- */

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN("fmi3EnterInitializationMode", INSTANTIATED)
    NEED(isfinite(startTime) && (!stopTimeDefined || (isfinite(stopTime) && stopTime >= startTime)),
         "fmi3EnterInitializationMode refused: start time %g, stop time %g", startTime,
         stopTimeDefined ? stopTime : NAN)
    fmi3Status s = END(inner.EnterInitializationMode(inst->inner, toleranceDefined, tolerance, startTime,
                                                     stopTimeDefined, stopTime));
    if (s <= fmi3Warning) inst->state = INITIALIZATION;
    return s;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    BEGIN("fmi3ExitInitializationMode", INITIALIZATION)
    fmi3Status s = END(inner.ExitInitializationMode(inst->inner));
    if (s <= fmi3Warning) inst->state = inst->model_exchange ? EVENT : STEP;
    return s;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    BEGIN("fmi3EnterEventMode", inst->model_exchange ? CONTINUOUS : 0)
    inst->state = EVENT;
    current = previous;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    BEGIN("fmi3EnterContinuousTimeMode", inst->model_exchange ? EVENT : 0)
    inst->state = CONTINUOUS;
    current = previous;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    /* only after event mode, which this FMU's co-simulation does not have */
    REFUSE("fmi3EnterStepMode", 0, "")
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    BEGIN("fmi3Terminate", EVENT | CONTINUOUS | STEP)
    fmi3Status s = END(inner.Terminate(inst->inner));
    if (s <= fmi3Warning) inst->state = TERMINATED;
    return s;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    BEGIN("fmi3Reset", ANY_STATE)
    fmi3Status s = END(inner.Reset(inst->inner));
    if (s <= fmi3Warning) inst->state = INSTANTIATED;
    return s;
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    REFUSE("fmi3EnterConfigurationMode", ANY_STATE, "this FMU has no structural parameters")
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    REFUSE("fmi3ExitConfigurationMode", ANY_STATE, "the FMU is not in configuration mode (it has "
           "no structural parameters)")
}

/* --- values -------------------------------------------------------------------------------- */

#define GETTABLE ANY_STATE
#define SETTABLE (INSTANTIATED | INITIALIZATION | EVENT | CONTINUOUS | STEP)

/* Per model (the build's -D options, wcr.fmi.build.add_fmi3_guard): WCR_ARRAY_VR, WCR_ARRAY_SIZE
   name the one Float64 array variable and its number of elements (the guide's waypoint table);
   WCR_INT32: the FMU has Int32 variables (forwarded). Every other variable is a scalar. */
#ifndef WCR_ARRAY_VR
#define WCR_ARRAY_VR 0xFFFFFFFFu
#define WCR_ARRAY_SIZE 1
#define WCR_ARRAY_NOTE "every variable of this FMU is a scalar"
#else
#define WCR_ARRAY_NOTE "every variable of this FMU is a scalar but its one Float64 array"
#endif
static size_t values_expected(const fmi3ValueReference vrs[], size_t n, int arrays) {
    size_t total = n;
    for (size_t i = 0; arrays && vrs && i < n; i++)
        if (vrs[i] == (fmi3ValueReference)WCR_ARRAY_VR) total += (size_t)WCR_ARRAY_SIZE - 1;
    return total;
}

/* nValues is the number of the variables' elements; n = 0 is OK and forwarded to nobody */
#define VALUES(call, values, arrays)                                                      \
    NEED(nValues == values_expected(valueReferences, nValueReferences, arrays), call " refused: %zu " \
         "values for %zu value references (" WCR_ARRAY_NOTE ")", nValues, nValueReferences) \
    NEED(nValueReferences == 0 || (valueReferences && values), call " refused: %zu value " \
         "references but a NULL array", nValueReferences)                                 \
    if (nValueReferences == 0) { current = previous; return fmi3OK; }
#define ARRAYS(call, values) VALUES(call, values, 0)

/* The getter and setter of a type this FMU has variables of: checked (BEGIN, VALUES; `arrays` 1
   for Float64, whose one array variable counts all its elements in nValues), then forwarded. */
#define FORWARDED_GET(Type, arrays)                                                        \
    fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference valueReferences[],  \
                             size_t nValueReferences, fmi3##Type values[], size_t nValues) { \
        BEGIN("fmi3Get" #Type, GETTABLE)                                                   \
        VALUES("fmi3Get" #Type, values, arrays)                                            \
        return END(inner.Get##Type(inst->inner, valueReferences, nValueReferences, values, nValues)); \
    }
#define FORWARDED(Type, arrays)                                                            \
    FORWARDED_GET(Type, arrays)                                                            \
    fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference valueReferences[],  \
                             size_t nValueReferences, const fmi3##Type values[], size_t nValues) { \
        BEGIN("fmi3Set" #Type, SETTABLE)                                                   \
        VALUES("fmi3Set" #Type, values, arrays)                                            \
        return END(inner.Set##Type(inst->inner, valueReferences, nValueReferences, values, nValues)); \
    }

FORWARDED(Float64, 1)
FORWARDED(Boolean, 0)
FORWARDED_GET(String, 0)

/* fmi3SetString checks each text as well, before anything is forwarded (P13) */
fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3String values[], size_t nValues) {
    BEGIN("fmi3SetString", SETTABLE)
    ARRAYS("fmi3SetString", values)
    for (size_t i = 0; i < nValueReferences; i++) {
        NEED(values[i], "fmi3SetString refused: the value for value reference %u is NULL (nothing was "
             "applied)", (unsigned)valueReferences[i])
        long bad = utf8_error(values[i]);
        NEED(bad < 0, "fmi3SetString refused: the text for value reference %u is not valid UTF-8 (byte "
             "0x%02x at offset %ld): nothing was applied", (unsigned)valueReferences[i],
             bad >= 0 ? (unsigned char)values[i][bad] : 0, bad)
    }
    return END(inner.SetString(inst->inner, valueReferences, nValueReferences, values, nValues));
}

/* The types this FMU has no variables of: refused naming the type (pythonfmu3 raised in Python,
   fmi3Fatal, or threw through C, an abort). */
#define NO_VARIABLES(Type, ctype)                                                          \
    fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference valueReferences[],  \
                             size_t nValueReferences, ctype values[], size_t nValues) {   \
        (void)valueReferences, (void)values, (void)nValues;                               \
        BEGIN("fmi3Get" #Type, GETTABLE)                                                   \
        if (nValueReferences == 0) { current = previous; return fmi3OK; }                 \
        NEED(0, "fmi3Get" #Type " refused: this FMU has no " #Type " variables (value reference %u)", \
             valueReferences ? (unsigned)valueReferences[0] : 0u)                         \
        return fmi3Error;                                                                 \
    }                                                                                     \
    fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference valueReferences[],  \
                             size_t nValueReferences, const ctype values[], size_t nValues) { \
        (void)valueReferences, (void)values, (void)nValues;                               \
        BEGIN("fmi3Set" #Type, SETTABLE)                                                   \
        if (nValueReferences == 0) { current = previous; return fmi3OK; }                 \
        NEED(0, "fmi3Set" #Type " refused: this FMU has no " #Type " variables (value reference %u): " \
             "nothing was applied", valueReferences ? (unsigned)valueReferences[0] : 0u)  \
        return fmi3Error;                                                                 \
    }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
#ifdef WCR_INT32
FORWARDED(Int32, 0)
#else
NO_VARIABLES(Int32, fmi3Int32)
#endif
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueReferences, (void)nValueReferences, (void)valueSizes, (void)values, (void)nValues;
    REFUSE("fmi3GetBinary", GETTABLE, "this FMU has no Binary variables")
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueReferences, (void)nValueReferences, (void)valueSizes, (void)values, (void)nValues;
    REFUSE("fmi3SetBinary", SETTABLE, "this FMU has no Binary variables: nothing was applied")
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)valueReferences, (void)nValueReferences, (void)values;
    REFUSE("fmi3GetClock", ANY_STATE, "this FMU has no clocks")
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)valueReferences, (void)nValueReferences, (void)values;
    REFUSE("fmi3SetClock", ANY_STATE, "this FMU has no clocks")
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference, (void)nDependencies;
    REFUSE("fmi3GetNumberOfVariableDependencies", ANY_STATE, "this FMU does not provide "
           "dependencies at run time (its modelDescription.xml's ModelStructure does)")
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent, (void)elementIndicesOfDependent, (void)independents;
    (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies;
    REFUSE("fmi3GetVariableDependencies", ANY_STATE, "this FMU does not provide dependencies at "
           "run time (its modelDescription.xml's ModelStructure does)")
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed;
    (void)sensitivity, (void)nSensitivity;
    REFUSE("fmi3GetDirectionalDerivative", ANY_STATE, "this FMU provides no directional derivatives "
           "(providesDirectionalDerivatives is false)")
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed;
    (void)sensitivity, (void)nSensitivity;
    REFUSE("fmi3GetAdjointDerivative", ANY_STATE, "this FMU provides no adjoint derivatives "
           "(providesAdjointDerivatives is false)")
}

/* --- clocks (none) --------------------------------------------------------------------------- */

#define NO_CLOCKS(call) REFUSE(call, ANY_STATE, "this FMU has no clocks")

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences, (void)nValueReferences, (void)intervals, (void)qualifiers;
    NO_CLOCKS("fmi3GetIntervalDecimal")
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions, (void)qualifiers;
    NO_CLOCKS("fmi3GetIntervalFraction")
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    NO_CLOCKS("fmi3GetShiftDecimal")
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    NO_CLOCKS("fmi3GetShiftFraction")
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences, (void)nValueReferences, (void)intervals;
    NO_CLOCKS("fmi3SetIntervalDecimal")
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    NO_CLOCKS("fmi3SetIntervalFraction")
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    NO_CLOCKS("fmi3SetShiftDecimal")
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    NO_CLOCKS("fmi3SetShiftFraction")
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    NO_CLOCKS("fmi3EvaluateDiscreteStates")
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    NO_CLOCKS("fmi3ActivateModelPartition")
}

/* --- FMU states ---------------------------------------------------------------------------- */

/* Wrap `made` (an inner state) into *state: a new handle if *state is NULL, else the live state
   of this instance that *state is (its inner state freed: FMI 3.0's re-use, P11). */
static fmi3Status hand_out(guard_instance *inst, fmi3FMUState *state, fmi3FMUState made, int machine) {
    guard_state *s = *state ? live_state(inst, *state) : NULL;
    if (s) {
        fmi3FMUState old = s->inner;
        s->inner = made;
        s->machine = machine;
        inner.FreeFMUState(inst->inner, &old);
        return fmi3OK;
    }
    s = malloc(sizeof *s);
    pthread_mutex_lock(&lock);
    uintptr_t handle = s ? live_add(s) : 0;
    pthread_mutex_unlock(&lock);
    if (!handle) {
        free(s);
        inner.FreeFMUState(inst->inner, &made);
        guard_logf(inst, fmi3Error, "out of memory for an FMU state");
        return fmi3Error;
    }
    s->magic = STATE_MAGIC;
    s->handle = handle;
    s->owner = inst->handle;
    s->machine = machine;
    s->inner = made;
    *state = (fmi3FMUState)handle;
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    BEGIN("fmi3GetFMUState", ANY_STATE)
    NEED(state, "fmi3GetFMUState refused: the address of the state is NULL")
    NEED(!*state || live_state(inst, *state), "fmi3GetFMUState refused: the state passed in for "
         "re-use is not a live FMU state of this instance (pass NULL for a new one)")
    fmi3FMUState made = NULL;
    fmi3Status s = END(inner.GetFMUState(inst->inner, &made));
    if (s > fmi3Warning || !made) {
        if (made && s != fmi3Fatal) inner.FreeFMUState(inst->inner, &made);
        return s > fmi3Warning ? s : fmi3Error;
    }
    return worst(s, hand_out(inst, state, made, inst->state));
}

/* The state restored brings back the FMI 3.0 state it was got in (the slave's Python restores its
   phase with it); a deserialized one leaves the state machine where it is. */
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    BEGIN("fmi3SetFMUState", ANY_STATE)
    guard_state *s = live_state(inst, state);
    NEED(s, "fmi3SetFMUState refused: %s", state ? "not a live FMU state of this instance (never got "
         "from it, or freed)" : "the state is NULL")
    fmi3Status status = END(inner.SetFMUState(inst->inner, s->inner));
    if (status <= fmi3Warning && s->machine) inst->state = s->machine;
    return status;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    BEGIN("fmi3FreeFMUState", ANY_STATE)
    NEED(state, "fmi3FreeFMUState refused: the address of the state is NULL")
    if (!*state) { current = previous; return fmi3OK; }
    guard_state *s = live_state(inst, *state);
    NEED(s, "fmi3FreeFMUState refused: not a live FMU state of this instance (never got from it, "
         "or freed already)")
    pthread_mutex_lock(&lock);
    live_remove(s->handle);
    s->magic = 0;
    pthread_mutex_unlock(&lock);
    fmi3Status status = inner.FreeFMUState(inst->inner, &s->inner);
    free(s);
    *state = NULL;
    return END(status);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    BEGIN("fmi3SerializedFMUStateSize", ANY_STATE)
    guard_state *s = live_state(inst, state);
    NEED(s, "fmi3SerializedFMUStateSize refused: not a live FMU state of this instance")
    NEED(size, "fmi3SerializedFMUStateSize refused: the address of the size is NULL")
    return END(inner.SerializedFMUStateSize(inst->inner, s->inner, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte serializedState[], size_t size) {
    BEGIN("fmi3SerializeFMUState", ANY_STATE)
    guard_state *s = live_state(inst, state);
    NEED(s, "fmi3SerializeFMUState refused: not a live FMU state of this instance")
    NEED(serializedState || size == 0, "fmi3SerializeFMUState refused: %zu bytes but a NULL array", size)
    size_t needed = 0;
    fmi3Status status = inner.SerializedFMUStateSize(inst->inner, s->inner, &needed);
    if (status == fmi3Fatal) inst->broken = 1;
    NEED(status <= fmi3Warning && frame.status <= fmi3Warning,
         "fmi3SerializeFMUState refused: the state's size could not be determined")
    NEED(size >= needed, "fmi3SerializeFMUState refused: the state needs %zu bytes, the array has %zu "
         "(ask fmi3SerializedFMUStateSize)", needed, size)
    NEED(serializedState, "fmi3SerializeFMUState refused: the array is NULL")
    return END(inner.SerializeFMUState(inst->inner, s->inner, serializedState, needed));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *state) {
    BEGIN("fmi3DeserializeFMUState", ANY_STATE)
    NEED(state, "fmi3DeserializeFMUState refused: the address of the state is NULL")
    NEED(serializedState || size == 0, "fmi3DeserializeFMUState refused: %zu bytes but a NULL array",
         size)
    /* pythonfmu copies `size` bytes into a Python bytes object first: a size no state of this FMU
       has (a master's mistake) read past the array or failed there with fmi3Fatal */
    NEED(size <= WCR_MAX_STATE_BYTES, "fmi3DeserializeFMUState refused: %zu bytes, more than any state of "
         "this FMU holds (%lu at most): nothing was read", size, (unsigned long)WCR_MAX_STATE_BYTES)
    NEED(!*state || live_state(inst, *state), "fmi3DeserializeFMUState refused: the state passed "
         "in for re-use is not a live FMU state of this instance (pass NULL for a new one)")
    static const fmi3Byte nothing[1] = {0};
    fmi3FMUState made = NULL;
    fmi3Status s = END(inner.DeserializeFMUState(inst->inner, serializedState ? serializedState : nothing,
                                                 size, &made));
    if (s > fmi3Warning || !made) {
        if (made && s != fmi3Fatal) inner.FreeFMUState(inst->inner, &made);
        return s > fmi3Warning ? s : fmi3Error;
    }
    return worst(s, hand_out(inst, state, made, 0));
}

/* --- model exchange ------------------------------------------------------------------------ */

#define ME_ONLY(states) (inst->model_exchange ? (states) : 0)

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    BEGIN("fmi3SetTime", ME_ONLY(EVENT | CONTINUOUS))
    NEED(isfinite(time), "fmi3SetTime refused: time %g is not finite", time)
    return END(inner.SetTime(inst->inner, time));
}

#define STATES(call, array, n, expected, what)                                              \
    NEED(n == expected, call " refused: %zu " what ", the FMU has %zu", n, expected)        \
    NEED(n == 0 || array, call " refused: %zu " what " but a NULL array", n)               \
    if (n == 0) { current = previous; return fmi3OK; }

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN("fmi3SetContinuousStates", ME_ONLY(EVENT | CONTINUOUS))
    STATES("fmi3SetContinuousStates", continuousStates, nContinuousStates, inst->n_states, "states")
    return END(inner.SetContinuousStates(inst->inner, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    BEGIN("fmi3GetContinuousStates", ME_ONLY(INITIALIZATION | EVENT | CONTINUOUS | TERMINATED))
    STATES("fmi3GetContinuousStates", continuousStates, nContinuousStates, inst->n_states, "states")
    return END(inner.GetContinuousStates(inst->inner, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    BEGIN("fmi3GetContinuousStateDerivatives", ME_ONLY(INITIALIZATION | EVENT | CONTINUOUS | TERMINATED))
    STATES("fmi3GetContinuousStateDerivatives", derivatives, nContinuousStates, inst->n_states, "states")
    return END(inner.GetContinuousStateDerivatives(inst->inner, derivatives, nContinuousStates));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nContinuousStates) {
    BEGIN("fmi3GetNominalsOfContinuousStates", ME_ONLY(ANY_STATE))
    STATES("fmi3GetNominalsOfContinuousStates", nominals, nContinuousStates, inst->n_states, "states")
    return END(inner.GetNominalsOfContinuousStates(inst->inner, nominals, nContinuousStates));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    BEGIN("fmi3GetEventIndicators", ME_ONLY(INITIALIZATION | EVENT | CONTINUOUS | TERMINATED))
    STATES("fmi3GetEventIndicators", eventIndicators, nEventIndicators, inst->n_indicators, "event indicators")
    return END(inner.GetEventIndicators(inst->inner, eventIndicators, nEventIndicators));
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates) {
    BEGIN("fmi3GetNumberOfContinuousStates", ANY_STATE)
    NEED(nContinuousStates, "fmi3GetNumberOfContinuousStates refused: the address of the number is NULL")
    *nContinuousStates = inst->n_states;
    current = previous;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators) {
    BEGIN("fmi3GetNumberOfEventIndicators", ANY_STATE)
    NEED(nEventIndicators, "fmi3GetNumberOfEventIndicators refused: the address of the number is NULL")
    *nEventIndicators = inst->n_indicators;
    current = previous;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    BEGIN("fmi3UpdateDiscreteStates", ME_ONLY(EVENT))
    fmi3Boolean need = fmi3False, terminate = fmi3False, nominals = fmi3False, values = fmi3False,
                defined = fmi3False;
    fmi3Float64 next = 0.0;
    fmi3Status s = END(inner.UpdateDiscreteStates(inst->inner, &need, &terminate, &nominals, &values,
                                                  &defined, &next));
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = need;
    if (terminateSimulation) *terminateSimulation = terminate;
    if (nominalsChanged) *nominalsChanged = nominals;
    if (valuesChanged) *valuesChanged = values;
    if (nextEventTimeDefined) *nextEventTimeDefined = defined;
    if (nextEventTime) *nextEventTime = defined ? next : 0.0;
    return s;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN("fmi3CompletedIntegratorStep", ME_ONLY(CONTINUOUS))
    /* pythonfmu3 answers this without Python (needsCompletedIntegratorStep is false) */
    if (enterEventMode) *enterEventMode = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    current = previous;
    return fmi3OK;
}

/* --- co-simulation ------------------------------------------------------------------------- */

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences, (void)nValueReferences, (void)orders, (void)values, (void)nValues;
    REFUSE("fmi3GetOutputDerivatives", ANY_STATE, "this FMU provides no output derivatives "
           "(maxOutputDerivativeOrder is 0)")
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    BEGIN("fmi3DoStep", inst->model_exchange ? 0 : STEP)
    NEED(isfinite(currentCommunicationPoint) && isfinite(communicationStepSize) && communicationStepSize >= 0,
         "fmi3DoStep refused: communication point %g, step size %g", currentCommunicationPoint,
         communicationStepSize)
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = currentCommunicationPoint;
    fmi3Status s = END(inner.DoStep(inst->inner, currentCommunicationPoint, communicationStepSize,
                                    noSetFMUStatePriorToCurrentPoint, &event, &terminate, &early, &last));
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = terminate;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = s <= fmi3Warning ? currentCommunicationPoint + communicationStepSize : last;
    return s;
}
