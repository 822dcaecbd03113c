/* The FMU's binary: a thin FMI 2.0 co-simulation layer in front of pythonfmu 0.7.0's binary
   (wcr/fmi/build.py: add_fmi2_guard builds it; wcr/stack_defects.py: fmi2_guard explains it).

   The build renames pythonfmu's binary to <modelIdentifier>_pythonfmu.so next to this one,
   which is <modelIdentifier>.so; it is loaded RTLD_LOCAL from this library's own folder at the
   first fmi2Instantiate and unloaded with this library. Every FMI 2.0 function is exported here
   and forwarded, after the checks that pythonfmu 0.7.0 lacks and no Python code can make:

   * H1  fmi2GetFMUstate into an existing state leaked it: states are wrapped here, and a state
         passed in for re-use has its inner state freed once the new one was made.
   * H2  Latin-1 bytes in fmi2SetString were fmi2Fatal: NULL and non-UTF-8 values are refused
         (fmi2Error, naming the value reference), all checked before anything is forwarded.
   * H3  fmi2GetBooleanStatus(fmi2Terminated) stayed true for good after one Discard: answered
         here, true only right after a refused doStep (retrying the same step is refused again)
         and where the FMU cannot go on (error state, terminated).
   * H4  a non-UTF-8 instance name segfaulted fmi2Instantiate: refused (NULL), with a message.
   * GUID fmi2Instantiate took any fmuGUID: one that is not the modelDescription.xml's is refused.
   * E   fmi2Instantiate undid only %20 of the resource URI: the URI is decoded here in full
         (file:///p, file:/p, file://localhost/p) and handed over in the one form pythonfmu
         reads back; a path it cannot represent (containing "%20") is refused, and so is a
         folder without resources/slavemodule.txt or the module it names (no FMU's: pythonfmu
         segfaulted on it, e.g. on "", a relative "resources" or file:///tmp).
   * Statuses: only fmi2DoStep could return anything but OK. The slave's Python reports a
         refusal of the current call (wcr_guard_refuse, found by the slave with an RTLD_NOLOAD
         lookup of this library; the current instance is a thread-local set around each
         forwarded call: pythonfmu runs the Python code on the caller's thread), so setters,
         initialisation, FMU-state calls etc. return fmi2Error at that call.
   * Logging: errors and warnings reach the master's logger whether or not logging is on;
         other messages only with logging on. Text is passed verbatim (every '%' doubled, the
         convention of the project's loggers, see docs/reliability.md), always valid UTF-8:
         the master's own bad bytes (in a name, URI, GUID quoted) as \xNN, and a text cut at
         its buffer's end never inside a character.
   * NULL or unknown components and FMU states, NULL arrays: refused with fmi2Error, no crash.
   * Handles: a component or FMU state handed to the master is a number, not an address: each
     one is new (a 64-bit counter, never re-used), so a handle of a freed instance or state
     finds nothing (fmi2Error, nothing touched) even where its memory went to a new one.
   * Threads: the status a call returns is kept in that call's own frame (on its thread's
     stack), never in the instance, so a call of another thread on the same instance cannot
     turn a refusal into fmi2OK.
     nvr = 0 (NULL arrays allowed) is fmi2OK and not forwarded (pythonfmu's getters failed).
   * Speed, not a defect: a doStep that only moves time (the slave says, after such a step, up to
     which time the next ones would too: the robot within its solver's last step, the inputs
     unchanged) is made here without Python; before any other call the slave is told the time
     (fmi2DoStep, settle). A master that only steps pays pythonfmu's call into Python once per
     solver step instead of once per step; results are the same to the bit. fmi2GetReal does
     not close the window: the slave's getReal moves to the time of the steps made here itself
     (window[0]), so a master that reads after every step pays one call into Python per step.
   * Speed, not a defect: fmi2GetReal of published outputs at a time such steps reach is
     answered here from values the slave computed ahead (wcr_guard_ahead: at the step that
     opened the window, the slave's own compiled evaluation at each time the next steps of the
     same size reach within it, the numbers its getReal would return, bit for bit), once the
     master was seen to read (the slave computes rows only then). Any value reference the slave
     did not publish there, any other time, a closed window: the slave's own getReal as before.
   * Speed, not a defect: an fmi2SetReal, while the window is open, of inputs the slave named
     (wcr_guard_noise), each within their bounds and within the slave's rounding noise of the
     value its integrator holds (the integrator takes such inputs as the ones it has: fmpy's
     interpolation between two equal table values flips a last bit now and then), is answered
     fmi2OK here and kept: the window stays open, and before any forwarded call (settle), or a
     read of such an input, the values are handed to the slave, after the time. The slave's own
     setter accepts every value within those bounds while stepping (TableSlave._write_plan).
   * Speed, not a defect: an fmi2SetReal that sets every value reference to the value it was
     last set to, bit for bit, by an fmi2SetReal the slave accepted (fmi2OK), with no call in
     between that may change a variable (anything but a getter, fmi2SetReal and an accepted
     fmi2DoStep), is answered fmi2OK here without Python: the slave would store the same
     values again and change nothing (masters set every input at every step, fmpy from its
     input table, most steps unchanged). It leaves an open window open (fmi2DoStep). Any
     other call, a refused or interrupted fmi2SetReal, a refused fmi2DoStep and the error
     state forget the values (fmi2SetReal: remember_set).

   The handle table, the path of pythonfmu's binary and the UTF-8 checks are fmu_src/guard_common.h,
   shared with fmu_src/fmi3_guard.c; everything that knows FMI 2.0 or a defect of pythonfmu is here.
   When pythonfmu is fixed, the build step can be dropped: the FMU works without this file. */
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

#include "fmi2Functions.h"

#define GUARD_HANDLE_BASE 0x57430000u   /* the first handle handed out (guard_common.h) */
#ifndef WCR_MAX_STATE_BYTES
#error "compile with -DWCR_MAX_STATE_BYTES=<wcr.fmi.state_format.MAX_BYTES> (wcr/fmi/build.py, guard_defines)"
#endif
#include "guard_common.h"

#define INSTANCE_MAGIC 0x57435247u   /* live instance */
#define STATE_MAGIC 0x57435253u      /* live FMU state */
#define MAX_CATEGORIES 16
#define MAX_REMEMBERED 65536          /* value references whose set values are remembered */

/* --- pythonfmu's binary ------------------------------------------------------------------ */

static struct {
    void *handle;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2DoStepTYPE *DoStep;
    fmi2GetRealStatusTYPE *GetRealStatus;
} inner;

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;

/* Load pythonfmu's binary (<this library's name>_pythonfmu.so in this library's folder); on
   failure, a message in `why`. Called with `lock` held. */
static int load_inner(char *why, size_t size) {
    if (inner.handle) return 1;
    char path[PATH_MAX + 32];
    if (!inner_binary_path(path, sizeof path, why, size)) return 0;
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        snprintf(why, size, "cannot load pythonfmu's binary: %s", dlerror());
        return 0;
    }
#define SYM(name)                                                                          \
    inner.name = (fmi2##name##TYPE *)dlsym(h, "fmi2" #name);                               \
    if (!inner.name) {                                                                     \
        snprintf(why, size, "pythonfmu's binary %s has no fmi2" #name, path);              \
        dlclose(h);                                                                        \
        return 0;                                                                          \
    }
    SYM(Instantiate) SYM(FreeInstance) SYM(SetDebugLogging) SYM(SetupExperiment)
    SYM(EnterInitializationMode) SYM(ExitInitializationMode) SYM(Terminate) SYM(Reset)
    SYM(GetReal) SYM(GetInteger) SYM(GetBoolean) SYM(GetString) SYM(SetReal) SYM(SetInteger)
    SYM(SetBoolean) SYM(SetString) SYM(GetFMUstate) SYM(SetFMUstate) SYM(FreeFMUstate)
    SYM(SerializedFMUstateSize) SYM(SerializeFMUstate) SYM(DeSerializeFMUstate) SYM(DoStep)
    SYM(GetRealStatus)
#undef SYM
    inner.handle = h;
    return 1;
}

/* Unloaded with this library, as the host unloaded pythonfmu's binary before (glibc keeps every
   object mapped while the finalisers at exit run, so this is safe at exit too). */
__attribute__((destructor)) static void unload_inner(void) {
    if (inner.handle) dlclose(inner.handle);
    inner.handle = NULL;
}

/* --- instances and states ---------------------------------------------------------------- */

typedef struct guard_instance {
    unsigned magic;
    fmi2Component inner;
    fmi2CallbackFunctions master;         /* the master's callbacks */
    fmi2CallbackFunctions callbacks;      /* what pythonfmu gets: our logger, env = this */
    char *name;
    int logging_on;
    size_t n_categories;
    char *categories[MAX_CATEGORIES];
    uintptr_t handle;                     /* the master's handle of it (0 while not live) */
    int last_step_refused;                /* the last doStep returned Discard */
    int cannot_go_on;                     /* error state or terminated (the slave reports it) */
    int errors_logged;                    /* messages of status Error or worse logged so far */
    /* Steps that only move time (see fmi2DoStep): written by the slave's Python through
       wcr_guard_window, [0] its time after a step that moved only time, [1] the latest time
       the following steps may reach so; [1] = -INFINITY: none (closed, [0] = NAN, before
       every other forwarded call but fmi2GetReal, which hands the time of the steps made here
       to the slave in [0]). */
    double window[2];
    double deferred_to;                   /* time reached by steps done here, not yet told (NAN) */
    /* Published values computed ahead (see fmi2GetReal), a block the slave's Python writes
       through wcr_guard_ahead: AHEAD_HEADER doubles (AHEAD_VALID: the rows valid, 0 whenever the
       window closes; AHEAD_READS: getReal calls since the slave last filled it; AHEAD_REACH:
       1 + the last row read since then, AHEAD_LAST its time; AHEAD_FROM, AHEAD_STEP: the last
       step made here), the ahead_rows rows' times, then the rows of ahead_width values;
       ahead_column[vr] (vr < ahead_columns) is vr's column, -1 for none. NULL: none (a slave
       that publishes none). */
    double *ahead;
    size_t ahead_rows, ahead_width, ahead_columns, ahead_cursor;
    int *ahead_column;
    /* Inputs set within the slave's rounding noise (see fmi2SetReal), a block the slave's Python
       writes through wcr_guard_noise: [0] valid (1 while the window is open with the values
       below; 0 whenever it closes; -1 while values are handed over, below), then the value the
       integrator holds of each of the noise_inputs inputs noise_vr[j], whose sets are accepted
       within [noise_low[j], noise_high[j]] and |v - held| <= noise_level * max(1, |v|); then,
       for each, the value kept here that a forwarded doStep hands to the slave (NAN: none; see
       fmi2DoStep). kept[j] the value set and not yet handed to the slave where is_kept[j]. */
    double *noise;
    size_t noise_inputs;
    unsigned *noise_vr;
    double *noise_low, *noise_high, *kept;
    unsigned char *is_kept;
    double noise_level;
    int any_kept;
    int time_unknown;                     /* the instance was reset or its FMU state set: with no
                                             OK step since (last_ok_end NAN), pythonfmu's
                                             fmi2LastSuccessfulTime is stale */
    double last_ok_end;                   /* currentCommunicationPoint + communicationStepSize of the
                                             last doStep that returned OK (NAN: none since the
                                             instance was made, reset or its state set):
                                             fmi2LastSuccessfulTime. pythonfmu's own answer is the
                                             start of its last doStep, also of a refused one (red
                                             team 13: OK with 7.5 s after a refused doStep(7.5, ..)
                                             of an FMU at 0.01 s) */
    /* The Python objects pythonfmu's binary holds one reference each to (the slave's class, the
       slave, its log queue), as the slave named them (wcr_guard_python_objects): each fmi2Fatal
       of pythonfmu's released all three once too often (rebalance). NULL: not named. */
    void *py_objects[3];
    /* The Real values the slave accepted (fmi2SetReal): set[vr] is the slave's value of vr if
       set_mark[vr] == set_epoch; forget_set moves the epoch. Allocated at the first accepted
       fmi2SetReal, for value references below MAX_REMEMBERED. */
    double *set;
    unsigned *set_mark;
    size_t set_size;
    unsigned set_epoch;
    struct guard_instance *next_free;
} guard_instance;

typedef struct guard_state {
    unsigned magic;
    uintptr_t handle;                     /* the master's handle of it */
    uintptr_t owner;                      /* its instance's handle */
    fmi2FMUstate inner;
} guard_state;

/* Instances are never returned to malloc: pythonfmu may call the logger of a freed instance,
   whose callbacks structure (inside the instance) must stay readable; they are reused. */
static guard_instance *free_instances = NULL;

static guard_instance *live_instance(fmi2Component c) {
    pthread_mutex_lock(&lock);
    guard_instance *inst = live_find(c);
    if (inst && inst->magic != INSTANCE_MAGIC) inst = NULL;
    pthread_mutex_unlock(&lock);
    return inst;
}

static guard_state *live_state(guard_instance *inst, fmi2FMUstate state) {
    pthread_mutex_lock(&lock);
    guard_state *s = live_find(state);
    if (s && (s->magic != STATE_MAGIC || s->owner != inst->handle)) s = NULL;
    pthread_mutex_unlock(&lock);
    return s;
}

/* --- text ---------------------------------------------------------------------------------- */

/* Log `text` verbatim through `cb`'s logger: as a printf format with every '%' doubled and no
   arguments (loggers that format print it unchanged; the project's own undo the doubling). */
static void log_with(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status,
                     const char *category, const char *text) {
    if (!cb || !cb->logger) return;
    /* valid UTF-8 only: a text cut at its buffer's end loses the character cut in two, bytes
       that break UTF-8 (from the master's own strings) are written as \xNN */
    char *valid = NULL;
    if (utf8_error(text) >= 0) {
        size_t n = strlen(text), lead = n;
        while (lead > 0 && n - lead < 4 && ((unsigned char)text[lead - 1] & 0xC0) == 0x80) lead--;
        if (lead > 0 && n - lead < 4) {
            unsigned c = (unsigned char)text[lead - 1];
            size_t length = (c & 0xE0) == 0xC0 ? 2 : (c & 0xF0) == 0xE0 ? 3 : (c & 0xF8) == 0xF0 ? 4 : 0;
            if (length > n - lead + 1) n = lead - 1;          /* an incomplete last character */
        }
        char *cut = strndup(text, n);
        valid = cut ? sanitized(cut) : NULL;
        free(cut);
        if (!valid) return;
        text = valid;
    }
    size_t n = strlen(text), k = 0;
    char *escaped = malloc(2 * n + 1);
    if (!escaped) {
        free(valid);
        return;
    }
    for (size_t i = 0; i < n; i++) {
        escaped[k++] = text[i];
        if (text[i] == '%') escaped[k++] = '%';
    }
    escaped[k] = 0;
    if (!category) {
        category = status == fmi2OK ? "logStatusOK" : status == fmi2Warning ? "logStatusWarning"
                 : status == fmi2Discard ? "logStatusDiscard" : status == fmi2Error ? "logStatusError"
                 : "logStatusFatal";
    }
    cb->logger(cb->componentEnvironment, name ? name : "?", status, category, escaped);
    free(escaped);
    free(valid);
}

/* Errors and warnings always; other messages only with logging on (and, if the master named
   categories, of those). */
static void guard_log(guard_instance *inst, fmi2Status status, const char *category, const char *text) {
    if (status == fmi2OK || status == fmi2Pending) {
        if (!inst->logging_on) return;
        if (inst->n_categories) {
            size_t i;
            for (i = 0; i < inst->n_categories; i++)
                if (category && strcmp(category, inst->categories[i]) == 0) break;
            if (i == inst->n_categories) return;
        }
    }
    if (status >= fmi2Error && status != fmi2Pending) inst->errors_logged++;
    log_with(&inst->master, inst->name, status, category, text);
}

static void guard_logf(guard_instance *inst, fmi2Status status, const char *format, ...) {
    char text[1024];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    guard_log(inst, status, NULL, text);
}

/* The logger pythonfmu calls (its component environment is our instance). pythonfmu passes
   each text as a format without arguments; the slave doubled its '%', pythonfmu's own texts
   may hold single ones: the doubling is undone and done again for every '%'. */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    (void)name;
    guard_instance *inst = (guard_instance *)env;
    if (!inst || inst->magic != INSTANCE_MAGIC || !message) return;
    size_t n = strlen(message), k = 0;
    char *text = malloc(n + 1);
    if (!text) return;
    for (size_t i = 0; i < n; i++) {
        text[k++] = message[i];
        if (message[i] == '%' && message[i + 1] == '%') i++;
    }
    text[k] = 0;
    guard_log(inst, status, category, text);
    free(text);
}

/* --- the current call, and what the slave reports of it --------------------------------- */

/* The call in progress on this thread: its instance and the status the slave raised in it.
   A frame lives on the stack of the FMI function that made it (BEGIN), so each call has its own
   status, whatever other threads do with the same instance. */
typedef struct call_frame {
    guard_instance *inst;
    fmi2Status status;                    /* raised by wcr_guard_refuse during the call */
    int interrupted;                      /* doStep re-forwarded after an interrupt (C12) */
    double catch_up;                      /* the time a catching-up doStep tells (NAN: none) */
    int settle_interrupted;               /* settle's catching-up doStep was interrupted (C12) */
} call_frame;

static __thread call_frame *current = NULL;

static fmi2Status worst(fmi2Status a, fmi2Status b) {
    if (a == fmi2Pending) a = fmi2OK;
    if (b == fmi2Pending) b = fmi2OK;
    return a > b ? a : b;
}

/* Called by the slave's Python (TableSlave) when it refuses the current call: that call then
   returns `status` (fmi2Warning, fmi2Discard or fmi2Error) or worse, and `message` is logged
   (status Error for a refusal, whether or not logging is on). Returns 1 if there is a current
   call on this thread (this library forwarded it), else 0: the slave then keeps its own way. */
__attribute__((visibility("default"))) int wcr_guard_refuse(int status, const char *message) {
    call_frame *call = current;
    if (!call || status < fmi2Warning || status > fmi2Error) return 0;
    call->status = worst(call->status, (fmi2Status)status);
    guard_log(call->inst, status == fmi2Warning ? fmi2Warning : fmi2Error, NULL, message ? message : "");
    return 1;
}

/* Called by the slave whenever its FMI state changes: whether it can go on (0: instantiated,
   initialisation mode, stepping) or not (1: error state, terminated). */
__attribute__((visibility("default"))) int wcr_guard_phase(int cannot_go_on) {
    call_frame *call = current;
    if (!call) return 0;
    call->inst->cannot_go_on = cannot_go_on != 0;
    return 1;
}

/* Asked by the slave's Python while it refuses a doStep: 1 if the guard forwarded that doStep
   again because the first forwarding was interrupted before the slave's code began (C12, see
   fmi2DoStep), else 0. */
__attribute__((visibility("default"))) int wcr_guard_interrupted(void) {
    call_frame *call = current;
    return call && call->interrupted;
}

/* The slave's window for steps that only move time (doubles the slave's Python writes; see
   fmi2DoStep): asked once, at the slave's construction inside fmi2Instantiate. NULL outside a
   call of this library. */
__attribute__((visibility("default"))) double *wcr_guard_window(void) {
    call_frame *call = current;
    return call ? call->inst->window : NULL;
}

/* Asked by the slave's Python in a doStep with a NaN step: the time to which the steps done
   here moved it (the slave then moves there, as those steps would have), or NAN (a refused
   step, as any NaN step). */
__attribute__((visibility("default"))) double wcr_guard_catch_up(void) {
    call_frame *call = current;
    return call ? call->catch_up : NAN;
}

enum { AHEAD_VALID, AHEAD_READS, AHEAD_REACH, AHEAD_LAST, AHEAD_FROM, AHEAD_STEP, AHEAD_HEADER };

/* The slave's block of published values computed ahead (see fmi2GetReal and the instance's
   `ahead`): rows of `width` values, value reference vrs[j] in column j, `rows` rows at most.
   Asked once, at the slave's construction inside fmi2Instantiate; NULL outside a call of this
   library, for sizes out of range, repeated value references or no memory. The memory lives
   until fmi2FreeInstance (after the slave is gone). */
__attribute__((visibility("default"))) double *wcr_guard_ahead(const unsigned *vrs, size_t width,
                                                               size_t rows) {
    call_frame *call = current;
    if (!call || !vrs || width == 0 || width > 4096 || rows == 0 || rows > 4096 || rows * width > (1u << 20))
        return NULL;                         /* at most 8 MB of values */
    guard_instance *inst = call->inst;
    size_t columns = 0;
    for (size_t j = 0; j < width; j++) {
        if (vrs[j] >= MAX_REMEMBERED) return NULL;
        if (vrs[j] >= columns) columns = (size_t)vrs[j] + 1;
    }
    double *block = calloc(AHEAD_HEADER + rows + rows * width, sizeof *block);
    int *column = malloc(columns * sizeof *column);
    if (!block || !column) {
        free(block);
        free(column);
        return NULL;
    }
    for (size_t i = 0; i < columns; i++) column[i] = -1;
    for (size_t j = 0; j < width; j++) {
        if (column[vrs[j]] != -1) {
            free(block);
            free(column);
            return NULL;
        }
        column[vrs[j]] = (int)j;
    }
    pthread_mutex_lock(&lock);
    free(inst->ahead);
    free(inst->ahead_column);
    inst->ahead = block;
    inst->ahead_column = column;
    inst->ahead_rows = rows;
    inst->ahead_width = width;
    inst->ahead_columns = columns;
    inst->ahead_cursor = 0;
    pthread_mutex_unlock(&lock);
    return block;
}

/* fmi2GetReal from the values computed ahead: 1 if every value reference is published there
   and a row is for the time the master is at (the steps made here, or the slave's own time),
   the window open; then `value` holds them. Counts the read either way. With `lock` held. */
static int read_ahead(guard_instance *inst, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    double *block = inst->ahead;
    if (!block) return 0;
    block[AHEAD_READS] += 1.0;
    if (inst->window[1] == -INFINITY || inst->cannot_go_on) return 0;
    double now = isnan(inst->deferred_to) ? inst->window[0] : inst->deferred_to;
    double valid = block[AHEAD_VALID];
    if (!(valid >= 1 && valid <= (double)inst->ahead_rows)) return 0;
    size_t rows = (size_t)valid, r = inst->ahead_cursor < rows ? inst->ahead_cursor : 0;
    const double *times = block + AHEAD_HEADER;
    if (!(times[r] == now)) {
        for (r = 0; r < rows && !(times[r] == now); r++) {}
        if (r == rows) return 0;
    }
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] >= inst->ahead_columns || inst->ahead_column[vr[i]] < 0) return 0;
    const double *row = block + AHEAD_HEADER + inst->ahead_rows + r * inst->ahead_width;
    for (size_t i = 0; i < nvr; i++) value[i] = row[inst->ahead_column[vr[i]]];
    inst->ahead_cursor = r + 1 < rows ? r + 1 : r;
    if (block[AHEAD_REACH] < (double)(r + 1)) block[AHEAD_REACH] = (double)(r + 1);
    block[AHEAD_LAST] = now;
    return 1;
}

/* The blocks the slave asked for (wcr_guard_ahead, wcr_guard_noise), freed. With `lock` held. */
static void free_blocks(guard_instance *inst) {
    free(inst->ahead);
    free(inst->ahead_column);
    inst->ahead = NULL;
    inst->ahead_column = NULL;
    inst->ahead_rows = inst->ahead_width = inst->ahead_columns = inst->ahead_cursor = 0;
    free(inst->noise);
    free(inst->noise_vr);
    free(inst->noise_low);
    free(inst->noise_high);
    free(inst->kept);
    free(inst->is_kept);
    inst->noise = inst->noise_low = inst->noise_high = inst->kept = NULL;
    inst->noise_vr = NULL;
    inst->is_kept = NULL;
    inst->noise_inputs = 0;
    inst->any_kept = 0;
}

/* The slave's block for inputs set within its rounding noise (see fmi2SetReal and the
   instance's `noise`): inputs vrs[j] (n of them, distinct), accepted while stepping within
   [low[j], high[j]], the same input for the integrator within `level` (relative). Asked once, at
   the slave's construction inside fmi2Instantiate; NULL outside a call of this library, for odd
   arguments or no memory. The memory lives until fmi2FreeInstance. */
__attribute__((visibility("default"))) double *wcr_guard_noise(const unsigned *vrs, const double *low,
                                                                const double *high, size_t n, double level) {
    call_frame *call = current;
    if (!call || !vrs || !low || !high || n == 0 || n > 64 || !(level >= 0 && level < 1)) return NULL;
    for (size_t j = 0; j < n; j++) {
        if (!(low[j] <= high[j])) return NULL;
        for (size_t k = 0; k < j; k++)
            if (vrs[k] == vrs[j]) return NULL;
    }
    guard_instance *inst = call->inst;
    double *block = calloc(1 + 2 * n, sizeof *block), *lo = malloc(n * sizeof *lo), *hi = malloc(n * sizeof *hi);
    double *kept = calloc(n, sizeof *kept);
    unsigned *vr = malloc(n * sizeof *vr);
    unsigned char *is_kept = calloc(n, 1);
    if (!block || !lo || !hi || !kept || !vr || !is_kept) {
        free(block); free(lo); free(hi); free(kept); free(vr); free(is_kept);
        return NULL;
    }
    memcpy(lo, low, n * sizeof *lo);
    memcpy(hi, high, n * sizeof *hi);
    memcpy(vr, vrs, n * sizeof *vr);
    for (size_t j = 0; j < n; j++) block[1 + n + j] = NAN;      /* nothing handed over */
    pthread_mutex_lock(&lock);
    free(inst->noise); free(inst->noise_low); free(inst->noise_high); free(inst->kept);
    free(inst->noise_vr); free(inst->is_kept);
    inst->noise = block;
    inst->noise_low = lo;
    inst->noise_high = hi;
    inst->kept = kept;
    inst->noise_vr = vr;
    inst->is_kept = is_kept;
    inst->noise_inputs = n;
    inst->noise_level = level;
    inst->any_kept = 0;
    pthread_mutex_unlock(&lock);
    return block;
}

static int holds_set(guard_instance *inst, fmi2ValueReference vr, double value);

/* The index of input vr in the noise block, noise_inputs for none. */
static size_t noise_input(const guard_instance *inst, fmi2ValueReference vr) {
    size_t j = 0;
    while (j < inst->noise_inputs && inst->noise_vr[j] != vr) j++;
    return j;
}

/* fmi2SetReal of inputs within the slave's rounding noise while the window is open: kept here
   (1), the call answered fmi2OK; 0: the slave must judge it. With `lock` held. */
static int keep_set(guard_instance *inst, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    double *block = inst->noise;
    if (!block || !(block[0] == 1.0) || inst->window[1] == -INFINITY || inst->cannot_go_on) return 0;
    for (size_t i = 0; i < nvr; i++) {
        size_t j = noise_input(inst, vr[i]);
        double v = value[i];
        if (j == inst->noise_inputs || !(inst->noise_low[j] <= v && v <= inst->noise_high[j]))
            return 0;
        /* |v - held| <= level * max(1, |v|), as same_inputs (in C only: no libm here) */
        double d = v - block[1 + j], size = v < 0 ? -v : v;
        if (d < 0) d = -d;
        if (!(d <= inst->noise_level * (size > 1.0 ? size : 1.0))) return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        size_t j = noise_input(inst, vr[i]);
        if (!inst->is_kept[j] && holds_set(inst, vr[i], value[i])) continue;   /* the slave's own */
        inst->kept[j] = value[i];
        inst->is_kept[j] = 1;
        inst->any_kept = 1;
    }
    return 1;
}

/* --- Real values the slave accepted (see fmi2SetReal) -------------------------------------- */

/* Forget them: none is known to be the slave's any more. With `lock` held. */
static void forget_set(guard_instance *inst) {
    if (++inst->set_epoch == 0) {            /* after 2^32 epochs: the marks start over */
        if (inst->set_mark) memset(inst->set_mark, 0, inst->set_size * sizeof *inst->set_mark);
        inst->set_epoch = 1;
    }
}

/* 1 if the slave holds `value` (bit for bit) as the value of vr. With `lock` held. */
static int holds_set(guard_instance *inst, fmi2ValueReference vr, double value) {
    return inst->set_mark != NULL && vr < inst->set_size && inst->set_mark[vr] == inst->set_epoch &&
           memcmp(&inst->set[vr], &value, sizeof value) == 0;
}

/* 1 if the slave holds value[i] (bit for bit) as the value of vr[i] for every i: setting them
   again would change nothing. */
static int unchanged_set(guard_instance *inst, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2Real value[]) {
    pthread_mutex_lock(&lock);
    /* (none while inputs are kept here: the set must come after them, which settle makes) */
    int same = inst->set_mark != NULL && !inst->cannot_go_on && !inst->any_kept;
    for (size_t i = 0; same && i < nvr; i++)
        same = holds_set(inst, vr[i], value[i]);
    pthread_mutex_unlock(&lock);
    return same;
}

/* After a forwarded fmi2SetReal: the values are the slave's if it accepted them (`accepted`),
   else nothing is known (a refused call changed nothing, but an interrupted one may have
   changed some). */
static void remember_set(guard_instance *inst, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2Real value[], int accepted) {
    pthread_mutex_lock(&lock);
    if (!accepted) {
        forget_set(inst);
        pthread_mutex_unlock(&lock);
        return;
    }
    size_t needed = inst->set_size;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] < MAX_REMEMBERED && vr[i] >= needed) needed = (size_t)vr[i] + 1;
    if (needed > inst->set_size) {
        double *values = realloc(inst->set, needed * sizeof *values);
        if (values) inst->set = values;
        unsigned *marks = values ? realloc(inst->set_mark, needed * sizeof *marks) : NULL;
        if (marks) {
            if (!inst->set_mark) inst->set_epoch = 1;
            memset(marks + inst->set_size, 0, (needed - inst->set_size) * sizeof *marks);
            inst->set_mark = marks;
            inst->set_size = needed;
        }
    }
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] < inst->set_size) {
            inst->set[vr[i]] = value[i];
            inst->set_mark[vr[i]] = inst->set_epoch;
        }
    }
    pthread_mutex_unlock(&lock);
}

static void forget_set_locked(guard_instance *inst) {
    pthread_mutex_lock(&lock);
    forget_set(inst);
    pthread_mutex_unlock(&lock);
}

/* pythonfmu 0.7.0's handle_py_exception, behind every fmi2Fatal of its binary once the slave
   exists (a Python exception out of a callback: C12's interrupt at the slave's first
   instruction), runs cleanPyObject, which releases the slave's class, the slave and its log queue
   and leaves the pointers as they were: the binary goes on using them and releases them again at
   fmi2FreeInstance. A slave that nothing else holds is freed inside that call; one that is held
   elsewhere is left a reference short, and after two the log queue is freed while the slave
   still holds it (a segfault when the collector meets it, seen at exit). So the guard holds one
   reference to each of the three from the slave's construction (wcr_guard_python_objects) to
   fmi2FreeInstance or fmi2Reset, which carries them through cleanPyObject, and takes one back
   after every fmi2Fatal of pythonfmu's (rebalance), under the GIL (libpython's functions found
   at run time: this library links none). */
static int (*py_gil_ensure)(void);
static void (*py_gil_release)(int);
static void (*py_incref)(void *);
static void (*py_decref)(void *);
static int (*py_is_initialized)(void);

static int python_functions(void) {
    if (!py_incref) {
        py_gil_ensure = (int (*)(void))dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
        py_gil_release = (void (*)(int))dlsym(RTLD_DEFAULT, "PyGILState_Release");
        py_decref = (void (*)(void *))dlsym(RTLD_DEFAULT, "Py_DecRef");
        py_is_initialized = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
        py_incref = (void (*)(void *))dlsym(RTLD_DEFAULT, "Py_IncRef");
    }
    return py_gil_ensure && py_gil_release && py_incref && py_decref && py_is_initialized &&
           py_is_initialized();
}

/* Take (1) or give back (0) one reference to each object of `objects`, under the GIL. */
static void python_references(void *const objects[3], int take) {
    if (!objects[0] || !python_functions()) return;
    int gil = py_gil_ensure();
    for (int i = 0; i < 3; i++)
        if (objects[i]) (take ? py_incref : py_decref)(objects[i]);
    py_gil_release(gil);
}

static void rebalance(guard_instance *inst) {
    python_references(inst->py_objects, 1);
}

/* An inner call's status, the references pythonfmu released with an fmi2Fatal taken back. */
static fmi2Status counted(guard_instance *inst, fmi2Status s) {
    if (s == fmi2Fatal) rebalance(inst);
    return s;
}

/* Named by the slave at its construction (inside fmi2Instantiate or fmi2Reset): the objects
   pythonfmu's binary holds, of which the guard holds one reference each from now on (see
   rebalance). 0 outside a call of this library, or where they were named already. */
__attribute__((visibility("default"))) int wcr_guard_python_objects(void *cls, void *slave, void *queue) {
    call_frame *call = current;
    if (!call || !cls || !slave || !queue || call->inst->py_objects[0] || !python_functions()) return 0;
    void *objects[3] = {cls, slave, queue};
    python_references(objects, 1);
    memcpy(call->inst->py_objects, objects, sizeof objects);
    return 1;
}

/* The window closes, with the rows and inputs it held. With `lock` held. */
static void close_window(guard_instance *inst) {
    inst->window[0] = NAN;
    inst->window[1] = -INFINITY;
    if (inst->ahead) inst->ahead[AHEAD_VALID] = 0.0;     /* the rows were for this window */
    if (inst->noise) inst->noise[0] = 0.0;               /* and the inputs it held */
}

/* Before any forwarded call: the window closes, and steps done here are told to the slave
   first (a doStep with a NaN step, wcr_guard_catch_up giving the time), then the inputs kept
   here (keep_set), so that the call finds the slave where the master put it. */
static void settle(guard_instance *inst, call_frame *frame) {
    pthread_mutex_lock(&lock);
    double to = inst->deferred_to, from = inst->window[0];
    inst->deferred_to = NAN;
    close_window(inst);
    pthread_mutex_unlock(&lock);
    if (!isnan(to)) {
        frame->catch_up = to;
        fmi2Status s = counted(inst, inner.DoStep(inst->inner, from, (fmi2Real)NAN, fmi2False));
        if (s == fmi2Fatal) {
            /* C12 (fmi2DoStep): an exception at the slave's very first instruction (a Ctrl-C's
               KeyboardInterrupt), nothing of it ran: told again; a doStep being settled for is
               then refused as interrupted */
            frame->settle_interrupted = 1;
            s = counted(inst, inner.DoStep(inst->inner, from, (fmi2Real)NAN, fmi2False));
        }
        frame->catch_up = NAN;
        frame->status = fmi2OK;              /* the catching-up is no part of the call's status */
        if (s != fmi2OK) {
            forget_set_locked(inst);
            inst->last_ok_end = from;        /* the model stayed there */
            guard_logf(inst, fmi2Error, "the steps to t = %.17g s, done by the FMU's binary, could not "
                       "be told to the model (doStep status %d): it stays at t = %.17g s", to, (int)s, from);
        }
    }
    /* then the inputs kept here (fmi2SetReal), as the master set them */
    fmi2ValueReference vrs[64];
    double values[64];
    size_t n = 0;
    pthread_mutex_lock(&lock);
    if (inst->any_kept) {
        for (size_t j = 0; j < inst->noise_inputs; j++) {
            if (inst->is_kept[j]) {
                vrs[n] = inst->noise_vr[j];
                values[n++] = inst->kept[j];
                inst->is_kept[j] = 0;
            }
        }
        inst->any_kept = 0;
    }
    pthread_mutex_unlock(&lock);
    if (n == 0) return;
    fmi2Status s = counted(inst, inner.SetReal(inst->inner, vrs, n, values));
    if (s != fmi2OK) {                       /* interrupted, as above (a refused set changes nothing) */
        frame->status = fmi2OK;
        s = counted(inst, inner.SetReal(inst->inner, vrs, n, values));
    }
    frame->status = fmi2OK;                  /* no part of the call's status either */
    remember_set(inst, vrs, n, values, s == fmi2OK);
    if (s != fmi2OK) guard_logf(inst, fmi2Error, "%zu input value(s) set before t = %.17g s (the first: value "
                    "reference %u = %.17g), which the FMU's binary kept, could not be handed to the model "
                    "(setReal status %d)", n, isnan(to) ? from : to, (unsigned)vrs[0], values[0], (int)s);
    pthread_mutex_lock(&lock);
    close_window(inst);                      /* the slave may have opened it again for itself */
    pthread_mutex_unlock(&lock);
}

/* the call's frame, without telling the slave the time (fmi2GetReal) */
#define OPEN_AS_IS(call)                                                                  \
    const char *call_name = call;                                                         \
    (void)call_name;                                                                      \
    call_frame frame = {inst, fmi2OK, 0, NAN, 0};                                         \
    call_frame *previous = current;                                                       \
    current = &frame;

#define OPEN(call)                                                                        \
    OPEN_AS_IS(call)                                                                      \
    settle(inst, &frame);

/* a call that changes no variable of the slave: the values set are still known */
#define BEGIN_KEEP(call)                                                                  \
    guard_instance *inst = live_instance(c);                                              \
    if (!inst) return fmi2Error;                                                          \
    OPEN(call)

/* any other call: the values set are forgotten (fmi2SetReal) */
#define BEGIN(call)                                                                       \
    guard_instance *inst = live_instance(c);                                              \
    if (!inst) return fmi2Error;                                                          \
    forget_set_locked(inst);                                                              \
    OPEN(call)

/* the forwarded call's status, or worse if the slave refused the call (GNU C statement
   expression: `status` is evaluated, i.e. the call made, before `current` is restored) */
#define END(forwarded)                                                                    \
    ({ fmi2Status status_ = counted(inst, (forwarded)); current = previous; worst(status_, frame.status); })

#define NEED(condition, ...)                                                              \
    if (!(condition)) {                                                                   \
        guard_logf(inst, fmi2Error, __VA_ARGS__);                                         \
        current = previous;                                                               \
        return fmi2Error;                                                                 \
    }

/* --- FMI 2.0 ------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

/* The path of a file URI (file:///p, file:/p, file://localhost/p), percent-decoded, in `out`;
   a location that is no URI is taken as a path, as pythonfmu did. 0 and a message if it is
   not a local file URI or not valid. */
static int resource_path(const char *uri, char *out, size_t size, char *why, size_t why_size) {
    const char *p = uri;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0) p += 9;
            else if (*p != '/') {
                snprintf(why, why_size, "the resource location %s names another host: only local "
                         "file URIs can be read", uri);
                return 0;
            }
        }
        if (*p != '/') {
            snprintf(why, why_size, "the resource location %s is not an absolute file URI", uri);
            return 0;
        }
    }
    size_t k = 0;
    for (; *p; p++) {
        unsigned char c = (unsigned char)*p;
        if (c == '%') {
            unsigned v;
            if (sscanf(p + 1, "%2x", &v) != 1 || !p[1] || !p[2] ||
                !strchr("0123456789abcdefABCDEF", p[1]) || !strchr("0123456789abcdefABCDEF", p[2])) {
                snprintf(why, why_size, "the resource location %s has a '%%' not followed by two "
                         "hexadecimal digits", uri);
                return 0;
            }
            c = (unsigned char)v;
            p += 2;
            if (c == 0) {
                snprintf(why, why_size, "the resource location %s encodes a NUL byte", uri);
                return 0;
            }
        }
        if (k + 1 >= size) {
            snprintf(why, why_size, "the resource location is longer than %zu bytes", size);
            return 0;
        }
        out[k++] = (char)c;
    }
    out[k] = 0;
    if (utf8_error(out) >= 0) {
        snprintf(why, why_size, "the resource folder's path (from %s) is not valid UTF-8", uri);
        return 0;
    }
    if (strstr(out, "%20")) {
        snprintf(why, why_size, "the resource folder %s contains \"%%20\", which pythonfmu 0.7.0 "
                 "would read as a space: unpack the FMU into another folder", out);
        return 0;
    }
    return 1;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    char why[PATH_MAX + 512];
    if (!functions || !functions->logger) {
        fprintf(stderr, "fmi2Instantiate refused: no callback functions with a logger were given "
                        "(FMI 2.0 requires one)\n");
        return NULL;
    }
    if (!instanceName) {
        log_with(functions, "?", fmi2Error, NULL, "fmi2Instantiate refused: the instance name is NULL");
        return NULL;
    }
    long bad = utf8_error(instanceName);
    if (bad >= 0) {
        char *shown = sanitized(instanceName);
        snprintf(why, sizeof why, "fmi2Instantiate refused: the instance name \"%s\" is not valid "
                 "UTF-8 (byte 0x%02x at offset %ld)", shown ? shown : "?",
                 (unsigned char)instanceName[bad], bad);
        log_with(functions, shown ? shown : "?", fmi2Error, NULL, why);
        free(shown);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        log_with(functions, instanceName, fmi2Error, NULL, "fmi2Instantiate refused: this FMU "
                 "supports co-simulation only (fmuType must be fmi2CoSimulation)");
        return NULL;
    }
    if (!fmuResourceLocation) {
        log_with(functions, instanceName, fmi2Error, NULL,
                 "fmi2Instantiate refused: the resource location is NULL");
        return NULL;
    }
    char path[PATH_MAX], location[PATH_MAX + 8];
    if (!resource_path(fmuResourceLocation, path, sizeof path, why, sizeof why)) {
        char text[sizeof why + 64];
        snprintf(text, sizeof text, "fmi2Instantiate refused: %s", why);
        log_with(functions, instanceName, fmi2Error, NULL, text);
        return NULL;
    }
    /* pythonfmu 0.7.0 segfaults on a folder without the slave module's name in it, or without
       that module */
    char module_file[PATH_MAX + 288];
    snprintf(module_file, sizeof module_file, "%s/slavemodule.txt", path);
    FILE *module = fopen(module_file, "rb");
    if (!module) {
        snprintf(why, sizeof why, "fmi2Instantiate refused: the resource location %s is not this "
                 "FMU's resources folder (%s cannot be read)", fmuResourceLocation, module_file);
        log_with(functions, instanceName, fmi2Error, NULL, why);
        return NULL;
    }
    char name[256] = "";
    int named = fgets(name, sizeof name, module) != NULL;
    fclose(module);
    name[strcspn(name, "\r\n")] = 0;
    named = named && name[0] && strspn(name, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                             "0123456789_") == strlen(name);
    snprintf(module_file, sizeof module_file, "%s/%s.py", path, name);
    FILE *script = named ? fopen(module_file, "rb") : NULL;
    if (!script) {
        snprintf(why, sizeof why, "fmi2Instantiate refused: the resource folder %s is not this FMU's "
                 "(its slavemodule.txt names %s%s%s, %s)", path, named ? "the slave module \"" : "no module",
                 named ? name : "", named ? "\"" : "", named ? "whose .py file is not in it" : "by a Python name");
        log_with(functions, instanceName, fmi2Error, NULL, why);
        return NULL;
    }
    fclose(script);
    snprintf(location, sizeof location, "file://%s", path);   /* pythonfmu cuts "file://" */
    /* FMI 2.0: fmuGUID is the GUID of the modelDescription.xml the master read; another one
       means the master would drive this FMU with another FMU's value references. */
    char guid[256];
    if (model_attribute(path, "guid", guid, sizeof guid) && (!fmuGUID || strcmp(fmuGUID, guid) != 0)) {
        char *shown = fmuGUID ? sanitized(fmuGUID) : NULL;
        snprintf(why, sizeof why, "fmi2Instantiate refused: fmuGUID %s%s%s is not this FMU's GUID "
                 "\"%s\" (its modelDescription.xml): the master read another FMU's model description",
                 fmuGUID ? "\"" : "", fmuGUID ? (shown ? shown : "?") : "NULL", fmuGUID ? "\"" : "", guid);
        free(shown);
        log_with(functions, instanceName, fmi2Error, NULL, why);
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
        char text[sizeof why + 64];
        snprintf(text, sizeof text, "fmi2Instantiate failed: %s", loaded ? "out of memory" : why);
        log_with(functions, instanceName, fmi2Error, NULL, text);
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    inst->name = strdup(instanceName);
    inst->master = *functions;
    inst->callbacks.logger = inner_logger;
    inst->callbacks.allocateMemory = functions->allocateMemory;
    inst->callbacks.freeMemory = functions->freeMemory;
    inst->callbacks.componentEnvironment = inst;
    inst->logging_on = loggingOn != fmi2False;
    inst->window[0] = NAN;
    inst->window[1] = -INFINITY;
    inst->deferred_to = inst->last_ok_end = NAN;
    inst->magic = INSTANCE_MAGIC;

    call_frame frame = {inst, fmi2OK, 0, NAN, 0}, *previous = current;
    current = &frame;
    /* pythonfmu logs only with logging on: it always gets it on, and guard_log filters */
    inst->inner = inner.Instantiate(inst->name, fmuType, fmuGUID, location, &inst->callbacks,
                                    visible, fmi2True);
    current = previous;

    pthread_mutex_lock(&lock);
    int registered = inst->inner && inst->name && (inst->handle = live_add(inst)) != 0;
    pthread_mutex_unlock(&lock);
    if (!registered) {
        if (inst->inner) {
            log_with(functions, instanceName, fmi2Error, NULL, "fmi2Instantiate failed: out of memory");
            inner.FreeInstance(inst->inner);
        } else if (!inst->errors_logged) {
            log_with(functions, instanceName, fmi2Error, NULL, "fmi2Instantiate failed: pythonfmu "
                     "could not make the Python slave (and said nothing)");
        }
        python_references(inst->py_objects, 0);     /* a slave made, then failed: let it go */
        memset(inst->py_objects, 0, sizeof inst->py_objects);
        inst->magic = 0;
        free(inst->name);
        pthread_mutex_lock(&lock);
        free_blocks(inst);
        inst->next_free = free_instances;
        free_instances = inst;
        pthread_mutex_unlock(&lock);
        return NULL;
    }
    return (fmi2Component)inst->handle;
}

void fmi2FreeInstance(fmi2Component c) {
    /* the handle is gone at once: a second fmi2FreeInstance of it, or any call through it,
       finds nothing (even once this memory serves a new instance, which gets a new handle) */
    pthread_mutex_lock(&lock);
    guard_instance *inst = live_find(c);
    if (inst && inst->magic == INSTANCE_MAGIC) live_remove(inst->handle);
    else inst = NULL;
    pthread_mutex_unlock(&lock);
    if (!inst) return;
    call_frame frame = {inst, fmi2OK, 0, NAN, 0}, *previous = current;
    current = &frame;
    /* the states the master did not free */
    for (;;) {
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
        inner.FreeFMUstate(inst->inner, &left->inner);
        free(left);
    }
    inner.FreeInstance(inst->inner);
    python_references(inst->py_objects, 0);         /* after pythonfmu let go of them */
    memset(inst->py_objects, 0, sizeof inst->py_objects);
    current = previous;
    pthread_mutex_lock(&lock);
    inst->magic = 0;
    inst->handle = 0;
    free(inst->name);
    inst->name = NULL;
    for (size_t i = 0; i < inst->n_categories; i++) free(inst->categories[i]);
    inst->n_categories = 0;
    free(inst->set);
    free(inst->set_mark);
    inst->set = NULL;
    inst->set_mark = NULL;
    inst->set_size = 0;
    free_blocks(inst);
    inst->next_free = free_instances;
    free_instances = inst;
    pthread_mutex_unlock(&lock);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging")
    NEED(nCategories == 0 || categories, "fmi2SetDebugLogging refused: %zu categories but no array",
         nCategories)
    for (size_t i = 0; i < nCategories; i++) {
        NEED(categories[i], "fmi2SetDebugLogging refused: category %zu is NULL", i)
    }
    for (size_t i = 0; i < inst->n_categories; i++) free(inst->categories[i]);
    inst->n_categories = 0;
    for (size_t i = 0; i < nCategories && i < MAX_CATEGORIES; i++)
        inst->categories[inst->n_categories++] = strdup(categories[i]);
    inst->logging_on = loggingOn != fmi2False;
    return END(inner.SetDebugLogging(inst->inner, fmi2True, 0, NULL));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN("fmi2SetupExperiment")
    return END(inner.SetupExperiment(inst->inner, toleranceDefined, tolerance, startTime,
                                     stopTimeDefined, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN("fmi2EnterInitializationMode")
    return END(inner.EnterInitializationMode(inst->inner));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN("fmi2ExitInitializationMode")
    return END(inner.ExitInitializationMode(inst->inner));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN("fmi2Terminate")
    fmi2Status s = END(inner.Terminate(inst->inner));
    if (s == fmi2OK) inst->cannot_go_on = 1;
    return s;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN("fmi2Reset")
    /* pythonfmu releases the slave and its queue and makes new ones, which name themselves: the
       guard's references to the old ones are given back once it has */
    void *old[3];
    memcpy(old, inst->py_objects, sizeof old);
    memset(inst->py_objects, 0, sizeof inst->py_objects);
    fmi2Status s = END(inner.Reset(inst->inner));
    python_references(old, 0);
    if (s == fmi2OK) {
        inst->cannot_go_on = inst->last_step_refused = 0;
        inst->last_ok_end = NAN;
        inst->time_unknown = 1;
    }
    return s;
}

/* nvr = 0 (FMI 2.0 allows NULL arrays then) is OK and forwarded to nobody: pythonfmu's getters
   failed on it */
#define ARRAYS(call, values)                                                               \
    NEED(nvr == 0 || (vr && values), call " refused: %zu value references but a NULL array", nvr) \
    if (nvr == 0) return END(fmi2OK);

/* A getter's array holds the declared kind's "unknown" (NaN, 0, false, "") before the slave
   writes it: a refused getter whose values pythonfmu does not copy back (an exception on its
   way, red team 12) leaves no stale memory of the master's in it */
#define PREFILL(values, unknown)                                                           \
    for (size_t i_ = 0; i_ < nvr; i_++) (values)[i_] = (unknown);

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    guard_instance *inst = live_instance(c);
    if (!inst) return fmi2Error;
    /* No settle: a getter changes nothing, so the window stays open; and after steps made here
       (fmi2DoStep) the slave's own getReal moves to the time they reached, which it finds in
       window[0] (greater than its time), as the catching-up doStep would have: a master that
       reads outputs after every step pays one call into Python per step, not two. A slave that
       could not move writes its time back there, and is told later (settle). */
    double to = NAN, from = NAN;
    int hand_over = 0;                   /* inputs kept here (fmi2SetReal): settle first */
    if (nvr > 0 && vr && value) {
        pthread_mutex_lock(&lock);
        if (read_ahead(inst, vr, nvr, value)) {
            pthread_mutex_unlock(&lock);
            return fmi2OK;
        }
        hand_over = inst->any_kept;
        if (!hand_over && !isnan(inst->deferred_to) && inst->deferred_to <= inst->window[1]) {
            to = inst->deferred_to;
            from = inst->window[0];
            inst->window[0] = to;
            inst->deferred_to = NAN;
        }
        pthread_mutex_unlock(&lock);
    }
    OPEN_AS_IS("fmi2GetReal")
    if (hand_over) settle(inst, &frame);
    ARRAYS("fmi2GetReal", value)
    PREFILL(value, (fmi2Real)NAN)
    fmi2Status s = END(inner.GetReal(inst->inner, vr, nvr, value));
    if (!isnan(to)) {
        pthread_mutex_lock(&lock);
        if (inst->window[0] != to) {         /* the slave did not move there: told later */
            inst->window[0] = from;
            inst->deferred_to = to;
        }
        pthread_mutex_unlock(&lock);
    }
    return s;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    BEGIN_KEEP("fmi2GetInteger")
    ARRAYS("fmi2GetInteger", value)
    PREFILL(value, 0)
    return END(inner.GetInteger(inst->inner, vr, nvr, value));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    BEGIN_KEEP("fmi2GetBoolean")
    ARRAYS("fmi2GetBoolean", value)
    PREFILL(value, fmi2False)
    return END(inner.GetBoolean(inst->inner, vr, nvr, value));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    BEGIN_KEEP("fmi2GetString")
    ARRAYS("fmi2GetString", value)
    PREFILL(value, "")
    return END(inner.GetString(inst->inner, vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    guard_instance *inst = live_instance(c);
    if (!inst) return fmi2Error;
    /* the values the slave holds already (accepted by the last fmi2SetReal of each, nothing that
       may change a variable since): storing them again would change nothing */
    if (nvr > 0 && vr && value) {
        pthread_mutex_lock(&lock);
        int kept = keep_set(inst, vr, nvr, value);
        pthread_mutex_unlock(&lock);
        if (kept) return fmi2OK;
    }
    if (nvr > 0 && vr && value && unchanged_set(inst, vr, nvr, value)) return fmi2OK;
    OPEN("fmi2SetReal")
    ARRAYS("fmi2SetReal", value)
    fmi2Status s = END(inner.SetReal(inst->inner, vr, nvr, value));
    remember_set(inst, vr, nvr, value, s == fmi2OK);
    return s;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger")
    ARRAYS("fmi2SetInteger", value)
    return END(inner.SetInteger(inst->inner, vr, nvr, value));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean")
    ARRAYS("fmi2SetBoolean", value)
    return END(inner.SetBoolean(inst->inner, vr, nvr, value));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    BEGIN("fmi2SetString")
    ARRAYS("fmi2SetString", value)
    for (size_t i = 0; i < nvr; i++) {
        NEED(value[i], "setString refused: the value for value reference %u is NULL (nothing was "
             "applied)", (unsigned)vr[i])
        long bad = utf8_error(value[i]);
        NEED(bad < 0, "setString refused: the text for value reference %u is not valid UTF-8 (byte "
             "0x%02x at offset %ld): nothing was applied", (unsigned)vr[i],
             bad >= 0 ? (unsigned char)value[i][bad] : 0, bad)
    }
    return END(inner.SetString(inst->inner, vr, nvr, value));
}

/* --- FMU states ---------------------------------------------------------------------------- */

/* Wrap `made` (an inner state) into *state: a new wrapper if *state is NULL, else the live state
   of this instance that *state is (its inner state freed: FMI 2.0's re-use, H1). */
static fmi2Status hand_out(guard_instance *inst, fmi2FMUstate *state, fmi2FMUstate made) {
    guard_state *s = *state ? live_state(inst, *state) : NULL;
    if (s) {
        fmi2FMUstate old = s->inner;
        s->inner = made;
        inner.FreeFMUstate(inst->inner, &old);
        return fmi2OK;
    }
    s = malloc(sizeof *s);
    pthread_mutex_lock(&lock);
    uintptr_t handle = s ? live_add(s) : 0;
    pthread_mutex_unlock(&lock);
    int added = handle != 0;
    if (!added) {
        free(s);
        inner.FreeFMUstate(inst->inner, &made);
        guard_logf(inst, fmi2Error, "out of memory for an FMU state");
        return fmi2Error;
    }
    s->magic = STATE_MAGIC;
    s->handle = handle;
    s->owner = inst->handle;
    s->inner = made;
    *state = (fmi2FMUstate)handle;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    BEGIN("fmi2GetFMUstate")
    NEED(state, "fmi2GetFMUstate refused: the address of the state is NULL")
    NEED(!*state || live_state(inst, *state), "fmi2GetFMUstate refused: the state passed in for "
         "re-use is not a live FMU state of this instance (pass NULL for a new one)")
    fmi2FMUstate made = NULL;
    fmi2Status s = END(inner.GetFMUstate(inst->inner, &made));
    if (s > fmi2Warning) {
        if (made) inner.FreeFMUstate(inst->inner, &made);
        return s;
    }
    return worst(s, hand_out(inst, state, made));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    BEGIN("fmi2SetFMUstate")
    guard_state *s = live_state(inst, state);
    NEED(s, "setFMUstate refused: %s", state ? "not a live FMU state of this instance (never got "
         "from it, or freed)" : "the state is NULL")
    fmi2Status status = END(inner.SetFMUstate(inst->inner, s->inner));
    if (status == fmi2OK) {
        inst->last_step_refused = 0;
        inst->last_ok_end = NAN;             /* the steps done here were before the state's time */
        inst->time_unknown = 1;
    }
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    BEGIN("fmi2FreeFMUstate")
    NEED(state, "fmi2FreeFMUstate refused: the address of the state is NULL")
    if (!*state) return END(fmi2OK);
    guard_state *s = live_state(inst, *state);
    NEED(s, "fmi2FreeFMUstate refused: not a live FMU state of this instance (never got from it, "
         "or freed already)")
    pthread_mutex_lock(&lock);
    live_remove(s->handle);
    s->magic = 0;
    pthread_mutex_unlock(&lock);
    fmi2Status status = inner.FreeFMUstate(inst->inner, &s->inner);
    free(s);
    *state = NULL;
    return END(status);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize")
    guard_state *s = live_state(inst, state);
    NEED(s, "serializeFMUstate refused: not a live FMU state of this instance")
    NEED(size, "fmi2SerializedFMUstateSize refused: the address of the size is NULL")
    return END(inner.SerializedFMUstateSize(inst->inner, s->inner, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    BEGIN("fmi2SerializeFMUstate")
    guard_state *s = live_state(inst, state);
    NEED(s, "serializeFMUstate refused: not a live FMU state of this instance")
    NEED(bytes || size == 0, "fmi2SerializeFMUstate refused: %zu bytes but a NULL array", size)
    size_t needed = 0;
    fmi2Status status = counted(inst, inner.SerializedFMUstateSize(inst->inner, s->inner, &needed));
    NEED(status <= fmi2Warning && frame.status <= fmi2Warning,
         "serializeFMUstate refused: its size could not be determined")
    NEED(size >= needed, "serializeFMUstate refused: the state needs %zu bytes, the array has %zu "
         "(ask fmi2SerializedFMUstateSize)", needed, size)
    return END(inner.SerializeFMUstate(inst->inner, s->inner, bytes, needed));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *state) {
    BEGIN("fmi2DeSerializeFMUstate")
    NEED(state, "fmi2DeSerializeFMUstate refused: the address of the state is NULL")
    NEED(serializedState || size == 0, "fmi2DeSerializeFMUstate refused: %zu bytes but a NULL array",
         size)
    /* pythonfmu copies `size` bytes into a Python bytes object first: a size no state of this FMU
       has (a master's mistake) read past the array or failed there with fmi2Fatal */
    NEED(size <= WCR_MAX_STATE_BYTES, "fmi2DeSerializeFMUstate refused: %zu bytes, more than any state of "
         "this FMU holds (%lu at most): nothing was read", size, (unsigned long)WCR_MAX_STATE_BYTES)
    NEED(!*state || live_state(inst, *state), "fmi2DeSerializeFMUstate refused: the state passed "
         "in for re-use is not a live FMU state of this instance (pass NULL for a new one)")
    static const fmi2Byte nothing[1] = {0};
    fmi2FMUstate made = NULL;
    fmi2Status s = END(inner.DeSerializeFMUstate(inst->inner, serializedState ? serializedState : nothing,
                                                 size, &made));
    if (s > fmi2Warning || !made) {
        if (made) inner.FreeFMUstate(inst->inner, &made);
        return s > fmi2Warning ? s : fmi2Error;
    }
    return worst(s, hand_out(inst, state, made));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    BEGIN("fmi2GetDirectionalDerivative")
    NEED(0, "fmi2GetDirectionalDerivative refused: this FMU provides no directional derivatives "
         "(providesDirectionalDerivative is false)")
    return END(fmi2Error);
}

/* --- co-simulation ------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BEGIN("fmi2SetRealInputDerivatives")
    NEED(0, "fmi2SetRealInputDerivatives refused: this FMU does not interpolate inputs "
         "(canInterpolateInputs is false)")
    return END(fmi2Error);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BEGIN("fmi2GetRealOutputDerivatives")
    NEED(0, "fmi2GetRealOutputDerivatives refused: this FMU provides no output derivatives "
         "(maxOutputDerivativeOrder is 0)")
    return END(fmi2Error);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    guard_instance *inst = live_instance(c);
    if (!inst) return fmi2Error;
    /* A step that only moves time is done here, without the slave's Python: after a step in
       which the slave did nothing but move time (the robot within its solver's last step, the
       inputs unchanged), it leaves its time and the latest time such steps can reach in
       `window`. A step from exactly the FMU's time, of a finite positive size that moves time,
       ending within the window, only moves time too: the slave's own first test of a doStep
       (TableSlave.do_step), made here. Any other call closes the window and tells the slave
       the time first (settle), so every other call, and any other step, finds it as the master
       left it; the slave may open it again in that call where the call left the model as it was
       (an fmi2SetReal of inputs within its integrator's rounding noise of those it holds:
       RobotSlave._reopen_window). */
    pthread_mutex_lock(&lock);
    double from = isnan(inst->deferred_to) ? inst->window[0] : inst->deferred_to;
    double end = currentCommunicationPoint + communicationStepSize;
    int here = currentCommunicationPoint == from && communicationStepSize > 0 &&
               communicationStepSize < INFINITY && end != currentCommunicationPoint &&
               end <= inst->window[1];
    if (here) {
        inst->deferred_to = end;
        if (inst->ahead) {                   /* for the slave's guess of the next steps */
            inst->ahead[AHEAD_FROM] = currentCommunicationPoint;
            inst->ahead[AHEAD_STEP] = communicationStepSize;
        }
    }
    /* A step that does not only move time, after steps made here and with no inputs kept: their
       time is handed to the slave's doStep in window[0] (greater than its time), as fmi2GetReal
       does, instead of by a catching-up doStep of its own (settle): the slave moves there first
       (RobotSlave.do_step) and says so by setting window[0] to NaN. One call into Python per
       solver step less. */
    double handed = NAN, handed_from = NAN;
    int handing = !here && (inst->any_kept || !isnan(inst->deferred_to));
    if (handing) {
        handed = inst->deferred_to;
        handed_from = inst->window[0];
        inst->deferred_to = NAN;
        close_window(inst);
        inst->window[0] = handed;
        if (inst->any_kept) {                /* and the inputs kept here, after the time */
            size_t n = inst->noise_inputs;
            for (size_t j = 0; j < n; j++) {
                inst->noise[1 + n + j] = inst->is_kept[j] ? inst->kept[j] : NAN;
                inst->is_kept[j] = 0;
            }
            inst->any_kept = 0;
            inst->noise[0] = -1.0;
        }
    }
    pthread_mutex_unlock(&lock);
    if (here) {
        inst->last_step_refused = 0;
        inst->last_ok_end = end;
        return fmi2OK;
    }
    OPEN_AS_IS("fmi2DoStep")
    if (!handing) settle(inst, &frame);
    fmi2Status forwarded = frame.settle_interrupted ? fmi2Fatal :
        counted(inst, inner.DoStep(inst->inner, currentCommunicationPoint, communicationStepSize,
                                   noSetFMUStatePriorToCurrentPoint));
    if (forwarded == fmi2Fatal) {
        /* C12: the slave's do_step catches every exception (BaseException) but one raised at its
           very first instruction, before its `try`: the interpreter runs a pending signal
           handler there (a Ctrl-C's KeyboardInterrupt, a SIGALRM timeout's exception arriving
           while pythonfmu's C code prepared the call), and pythonfmu makes that fmi2Fatal.
           Nothing of the step ran. The step is refused instead, in the slave's words: it is
           forwarded once more with a NaN step, which the slave refuses (changing nothing), and
           the slave, asking wcr_guard_interrupted, words the refusal as an interrupt. */
        frame.interrupted = 1;
        forwarded = counted(inst, inner.DoStep(inst->inner, currentCommunicationPoint, (fmi2Real)NAN,
                                               noSetFMUStatePriorToCurrentPoint));
        frame.interrupted = 0;
        if (forwarded != fmi2Discard) {      /* interrupted again: refused all the same */
            guard_logf(inst, fmi2Error, "doStep at t = %.9g s refused: interrupted before the "
                       "call completed: nothing of it was applied", currentCommunicationPoint);
            forwarded = fmi2Discard;
        }
    }
    fmi2Status s = END(forwarded);
    if (handing) {
        fmi2ValueReference vrs[64];
        double values[64];
        size_t n_handed = 0;
        pthread_mutex_lock(&lock);
        if (!isnan(handed)) {
            if (s != fmi2OK && inst->window[0] == handed) {
                /* the slave did not move there (interrupted twice, or refused before): told later */
                inst->window[0] = handed_from;
                inst->deferred_to = handed;
            }
        }
        if (inst->noise) {
            size_t n = inst->noise_inputs;
            int taken = inst->noise[0] != -1.0;      /* the slave took them (it wrote 0) */
            for (size_t j = 0; j < n; j++) {
                double v = inst->noise[1 + n + j];
                if (isnan(v)) continue;
                inst->noise[1 + n + j] = NAN;
                if (taken) {
                    vrs[n_handed] = inst->noise_vr[j];
                    values[n_handed++] = v;
                } else {                             /* not taken: kept again, handed later */
                    inst->kept[j] = v;
                    inst->is_kept[j] = 1;
                    inst->any_kept = 1;
                }
            }
            if (!taken) inst->noise[0] = 0.0;
        }
        pthread_mutex_unlock(&lock);
        if (n_handed && s == fmi2OK) remember_set(inst, vrs, n_handed, values, 1);
    }
    if (s == fmi2OK) inst->last_step_refused = 0, inst->last_ok_end = end;
    else if (s == fmi2Discard) inst->last_step_refused = 1;
    if (s != fmi2OK) forget_set_locked(inst);     /* a refused step: what it changed is unknown */
    return s;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN("fmi2CancelStep")
    NEED(0, "fmi2CancelStep refused: no doStep is pending (this FMU steps synchronously)")
    return END(fmi2Error);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN_KEEP("fmi2GetStatus")
    (void)s;
    NEED(value, "fmi2GetStatus refused: the address of the value is NULL")
    /* fmi2DoStepStatus is defined only after a doStep returned fmi2Pending, which never happens */
    return END(fmi2Discard);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN_KEEP("fmi2GetRealStatus")
    NEED(value, "fmi2GetRealStatus refused: the address of the value is NULL")
    if (s != fmi2LastSuccessfulTime) return END(fmi2Discard);
    if (!isnan(inst->last_ok_end)) {          /* the end of the last step answered OK */
        *value = inst->last_ok_end;
        return END(fmi2OK);
    }
    if (inst->time_unknown) {
        /* pythonfmu keeps the end of the last doStep it made through fmi2Reset and fmi2SetFMUstate
           (red team 12: OK with 0.02 s for an FMU restored to t = 0): not answered with it */
        guard_logf(inst, fmi2Warning, "fmi2GetRealStatus(fmi2LastSuccessfulTime): no step since the instance "
                   "was reset or its FMU state set, so no last successful time is known here (ask after a doStep)");
        return END(fmi2Discard);
    }
    return END(inner.GetRealStatus(inst->inner, s, value));       /* no step yet */
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN_KEEP("fmi2GetIntegerStatus")
    (void)s;
    NEED(value, "fmi2GetIntegerStatus refused: the address of the value is NULL")
    return END(fmi2Discard);             /* FMI 2.0 defines no integer status */
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN_KEEP("fmi2GetBooleanStatus")
    NEED(value, "fmi2GetBooleanStatus refused: the address of the value is NULL")
    if (s != fmi2Terminated) return END(fmi2Discard);
    /* true where the FMU wants the simulation to end: right after a refused doStep (the same
       step would be refused again) and where it cannot go on; false once it went on */
    *value = (inst->last_step_refused || inst->cannot_go_on) ? fmi2True : fmi2False;
    return END(fmi2OK);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN_KEEP("fmi2GetStringStatus")
    (void)s;
    NEED(value, "fmi2GetStringStatus refused: the address of the value is NULL")
    return END(fmi2Discard);             /* fmi2PendingStatus: no doStep is ever pending */
}
