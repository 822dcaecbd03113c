/* A small FMI 3.0 master in C that makes the calls a careless or hostile host makes, one
   scenario per process (tests/test_fmi3_guard.py runs each in a child process and checks its
   exit status: a crash of pythonfmu3's binary shows as a signal, not as a failed assertion).

   fmi3_probe UNZIPDIR TOKEN SCENARIO VR_M VR_U_R1 VR_MESSAGE VR_X [ARGUMENT]

   SCENARIO "sequence" runs ARGUMENT, call sequences separated by ',' (each on a new
   co-simulation instance), one letter per call: i enter / x exit initialisation, s doStep
   (10 ms from the instance's time), t terminate, r reset, u / U a valid / refused torque,
   m / M a valid / refused mass, g getFMUState (a new state), G setFMUState (the last one got),
   f freeFMUState (the last one got), k serialize and deserialize the last state got (a new
   state), d getContinuousStateDerivatives; a sequence that starts with '@' runs on a
   model-exchange instance, with also e enter event mode, c enter continuous-time mode, p
   updateDiscreteStates, a setTime (10 ms on), z setContinuousStates (the states got, or zeros),
   n getEventIndicators, q completedIntegratorStep. It prints "call K LETTER STATUS" for each.

   It loads UNZIPDIR/binaries/x86_64-linux/WallClimbingRobot.so (dlopen, RTLD_LOCAL) and prints
   one line "key value" per result as it goes (flushed: a crash keeps what came before). Statuses
   are numbers (0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal). Every message logged is printed as
   "log STATUS TEXT". Exit status 0 if the scenario ran to its end, 3 if the binary cannot be loaded. */
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

static void *lib;
static fmi3ValueReference VR_M, VR_U, VR_MSG, VR_X;
static char resources[4096];
static const char *token;

#define F(name) ((name##TYPE *)sym(#name))
static void *sym(const char *name) {
    void *p = dlsym(lib, name);
    if (!p) { printf("missing %s\n", name); fflush(stdout); exit(4); }
    return p;
}

static void out(const char *key, long value) { printf("%s %ld\n", key, value); fflush(stdout); }
static void outd(const char *key, double value) { printf("%s %.17g\n", key, value); fflush(stdout); }

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env, (void)category;
    char line[600];
    snprintf(line, sizeof line, "%s", message ? message : "(null)");
    for (char *q = line; *q; q++) if (*q == '\n') *q = ' ';
    printf("log %d %s\n", (int)status, line);
    fflush(stdout);
}

static fmi3Instance cs(const char *name, const char *tok) {
    return F(fmi3InstantiateCoSimulation)(name, tok, resources, fmi3False, fmi3False, fmi3False, fmi3False,
                                          NULL, 0, NULL, logger, NULL);
}

static fmi3Instance me(const char *name) {
    return F(fmi3InstantiateModelExchange)(name, token, resources, fmi3False, fmi3False, NULL, logger);
}

static double get(fmi3Instance c, fmi3ValueReference vr) {
    double v = -12345.0;
    F(fmi3GetFloat64)(c, &vr, 1, &v, 1);
    return v;
}

static int set(fmi3Instance c, fmi3ValueReference vr, double v) {
    return F(fmi3SetFloat64)(c, &vr, 1, &v, 1);
}

static int init(fmi3Instance c) {
    int a = F(fmi3EnterInitializationMode)(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    int b = F(fmi3ExitInitializationMode)(c);
    return a > b ? a : b;
}

static int step(fmi3Instance c, double t, double h) {
    fmi3Boolean event = 0, terminate = 0, early = 0;
    fmi3Float64 last = 0;
    return F(fmi3DoStep)(c, t, h, fmi3True, &event, &terminate, &early, &last);
}


/* two threads on one instance: one makes refused calls, the other valid ones */
static fmi3Instance shared;
static int wrong_status[2];
static void *caller(void *arg) {
    int bad = arg != NULL;
    for (int k = 0; k < 200; k++) {
        int st = set(shared, bad ? VR_M : VR_U, bad ? -1.0 : 1.0);
        if (st != (bad ? fmi3Error : fmi3OK)) wrong_status[bad]++;
    }
    return NULL;
}

static long rss_kb(void) {
    FILE *f = fopen("/proc/self/statm", "r");
    long pages = 0, resident = 0;
    if (f) { if (fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0; fclose(f); }
    return resident * 4;
}

static void sequence(const char *codes) {
    int k = 0;
    while (*codes) {
        int model_exchange = *codes == '@';
        if (model_exchange) codes++;
        fmi3Instance c = model_exchange ? me("robot") : cs("robot", token);
        double t = 0.0;
        fmi3FMUState states[64];
        int n = 0;
        for (; *codes && *codes != ','; codes++, k++) {
            int st = -1;
            double d[10];
            switch (*codes) {
            case 'i': st = F(fmi3EnterInitializationMode)(c, fmi3False, 0.0, 0.0, fmi3False, 0.0); break;
            case 'x': st = F(fmi3ExitInitializationMode)(c); break;
            case 's': st = step(c, t, 0.01); if (st == fmi3OK) t += 0.01; break;
            case 't': st = F(fmi3Terminate)(c); break;
            case 'r': st = F(fmi3Reset)(c); t = 0.0; break;
            case 'u': st = set(c, VR_U, 0.5); break;
            case 'U': st = set(c, VR_U, 1e9); break;
            case 'm': st = set(c, VR_M, 2.0); break;
            case 'M': st = set(c, VR_M, -1.0); break;
            case 'g': if (n < 64) { states[n] = NULL; st = F(fmi3GetFMUState)(c, &states[n]); if (st == fmi3OK) n++; } break;
            case 'G': st = F(fmi3SetFMUState)(c, n ? states[n - 1] : NULL); break;
            case 'f': if (n) { st = F(fmi3FreeFMUState)(c, &states[n - 1]); n--; } break;
            case 'k':
                if (n && n < 64) {
                    size_t size = 0;
                    st = F(fmi3SerializedFMUStateSize)(c, states[n - 1], &size);
                    fmi3Byte *bytes = malloc(size ? size : 1);
                    if (st == fmi3OK) st = F(fmi3SerializeFMUState)(c, states[n - 1], bytes, size);
                    states[n] = NULL;
                    if (st == fmi3OK) st = F(fmi3DeserializeFMUState)(c, bytes, size, &states[n]);
                    if (st == fmi3OK) n++;
                    free(bytes);
                }
                break;
            case 'd': st = F(fmi3GetContinuousStateDerivatives)(c, d, 10); break;
            case 'e': st = F(fmi3EnterEventMode)(c); break;
            case 'c': st = F(fmi3EnterContinuousTimeMode)(c); break;
            case 'p': {
                fmi3Boolean a, b, e, v, n;
                fmi3Float64 next;
                st = F(fmi3UpdateDiscreteStates)(c, &a, &b, &e, &v, &n, &next);
                break;
            }
            case 'a': st = F(fmi3SetTime)(c, t += 0.01); break;
            case 'z': {
                double x[10] = {0};
                F(fmi3GetContinuousStates)(c, x, 10);       /* refused where not allowed: zeros */
                st = F(fmi3SetContinuousStates)(c, x, 10);
                break;
            }
            case 'n': { double z[5]; st = F(fmi3GetEventIndicators)(c, z, 5); break; }
            case 'q': {
                fmi3Boolean enter, stop;
                st = F(fmi3CompletedIntegratorStep)(c, fmi3True, &enter, &stop);
                break;
            }
            }
            printf("call %d %c %d\n", k, *codes, st);
            fflush(stdout);
        }
        F(fmi3FreeInstance)(c);
        if (*codes == ',') codes++;
    }
}

int main(int argc, char **argv) {
    if (argc < 8) { fprintf(stderr, "usage: see the source\n"); return 2; }
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/WallClimbingRobot.so", argv[1]);
    snprintf(resources, sizeof resources, "%s/resources/", argv[1]);
    token = argv[2];
    const char *s = argv[3];
    VR_M = atoi(argv[4]); VR_U = atoi(argv[5]); VR_MSG = atoi(argv[6]); VR_X = atoi(argv[7]);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "cannot load %s: %s\n", path, dlerror()); return 3; }

    if (!strcmp(s, "setter_refused")) {
        /* a mass of -1 kg and a torque of 1e9 N.m: refused by the slave's Python */
        fmi3Instance c = cs("robot", token);
        out("instantiated", c != NULL);
        out("set_mass", set(c, VR_M, -1.0));
        outd("mass", get(c, VR_M));
        out("set_torque", set(c, VR_U, 1e9));
        outd("torque", get(c, VR_U));
        out("set_good", set(c, VR_U, 1.0));
        outd("torque_good", get(c, VR_U));
        out("init", init(c));
        out("step", step(c, 0.0, 0.01));
        out("set_fixed_after_init", set(c, VR_M, 2.0));
        out("step2", step(c, 0.01, 0.01));
        outd("x", get(c, VR_X));
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "freed_handle")) {
        /* a call through the handle of a freed instance after a new one was made */
        fmi3Instance a = cs("a", token);
        F(fmi3FreeInstance)(a);
        fmi3Instance b = cs("b", token);
        out("b_made", b != NULL);
        out("same_address", a == b);
        out("set_through_a", set(a, VR_U, 7.0));
        outd("b_torque", get(b, VR_U));
        F(fmi3FreeInstance)(a);            /* a second free of a */
        out("b_after_double_free", set(b, VR_U, 2.0));
        outd("b_torque2", get(b, VR_U));
        F(fmi3FreeInstance)(b);
    } else if (!strcmp(s, "wrong_state")) {
        /* calls the FMI 3.0 state machine does not allow where they are made */
        fmi3Instance c = cs("robot", token);
        out("step_before_init", step(c, 0.0, 0.01));
        double d[10];
        out("derivatives_in_cs", F(fmi3GetContinuousStateDerivatives)(c, d, 10));
        out("enter_init", F(fmi3EnterInitializationMode)(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
        out("enter_init_again", F(fmi3EnterInitializationMode)(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
        out("step_in_init", step(c, 0.0, 0.01));
        out("exit_init", F(fmi3ExitInitializationMode)(c));
        out("exit_init_again", F(fmi3ExitInitializationMode)(c));
        out("enter_configuration", F(fmi3EnterConfigurationMode)(c));
        out("step_after_configuration", step(c, 0.0, 0.01));
        out("enter_continuous_time_in_cs", F(fmi3EnterContinuousTimeMode)(c));
        out("terminate", F(fmi3Terminate)(c));
        out("step_after_terminate", step(c, 0.01, 0.01));
        out("set_input_after_terminate", set(c, VR_U, 3.0));
        F(fmi3FreeInstance)(c);
        fmi3Instance m = me("me");
        out("me_step", step(m, 0.0, 0.01));
        out("me_set_time_before_init", F(fmi3SetTime)(m, 1.0));
        F(fmi3FreeInstance)(m);
    } else if (!strcmp(s, "token")) {
        fmi3Instance c = cs("robot", "not-the-token");
        out("other_token_instantiated", c != NULL);
        if (c) F(fmi3FreeInstance)(c);
        c = cs("robot", NULL);
        out("null_token_instantiated", c != NULL);
        if (c) F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "state_reuse")) {
        /* fmi3GetFMUState into an existing state: the old one must be freed or re-used */
        fmi3Instance c = cs("robot", token);
        init(c);
        fmi3FMUState st = NULL;
        out("get", F(fmi3GetFMUState)(c, &st));
        fmi3FMUState first = st;
        out("get_reuse", F(fmi3GetFMUState)(c, &st));
        out("reused_same_handle", st == first);
        out("free", F(fmi3FreeFMUState)(c, &st));
        out("freed_is_null", st == NULL);
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "state_garbage")) {
        fmi3Instance c = cs("robot", token);
        init(c);
        out("set_null_state", F(fmi3SetFMUState)(c, NULL));
        static double junk[8] = {1, 2, 3, 4, 5, 6, 7, 8};
        out("set_garbage_state", F(fmi3SetFMUState)(c, (fmi3FMUState)junk));
        out("step_after", step(c, 0.0, 0.01));
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "state_freed")) {
        fmi3Instance c = cs("robot", token);
        init(c);
        fmi3FMUState st = NULL, kept;
        F(fmi3GetFMUState)(c, &st);
        kept = st;
        out("free", F(fmi3FreeFMUState)(c, &st));
        out("set_freed_state", F(fmi3SetFMUState)(c, kept));
        out("step_after", step(c, 0.0, 0.01));
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "serialize_sizes")) {
        fmi3Instance c = cs("robot", token);
        init(c);
        step(c, 0.0, 0.01);
        fmi3FMUState st = NULL;
        F(fmi3GetFMUState)(c, &st);
        size_t n = 0;
        out("size_status", F(fmi3SerializedFMUStateSize)(c, st, &n));
        out("size", (long)n);
        /* the master's buffer is 1 MB and it says so: pythonfmu3 copies that many bytes out of a
           Python bytes object of n bytes (a read past its end) */
        size_t big = 1 << 20;
        char *buffer = malloc(big);
        memset(buffer, 0x55, big);
        out("serialize_big", F(fmi3SerializeFMUState)(c, st, (fmi3Byte *)buffer, big));
        long beyond = 0;
        for (size_t i = n; i < big; i++) beyond += buffer[i] != 0x55;
        out("bytes_written_beyond_the_state", beyond);
        out("serialize_small", F(fmi3SerializeFMUState)(c, st, (fmi3Byte *)buffer, n / 2));
        out("serialize_null", F(fmi3SerializeFMUState)(c, st, NULL, n));
        free(buffer);
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "deserialize_bad")) {
        fmi3Instance c = cs("robot", token);
        init(c);
        const char *bad = "{\"not\": \"a state\"}";
        fmi3FMUState st = NULL;
        out("deserialize_bad", F(fmi3DeserializeFMUState)(c, (const fmi3Byte *)bad, strlen(bad), &st));
        out("state_made", st != NULL);
        if (st) out("set_bad", F(fmi3SetFMUState)(c, st));
        out("step_after", step(c, 0.0, 0.01));
        st = NULL;
        out("deserialize_null", F(fmi3DeserializeFMUState)(c, NULL, 10, &st));
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "python_exception")) {
        /* an Int32 getter: the slave has no Int32 variables; pythonfmu3's own get_int32 raises */
        fmi3Instance c = cs("robot", token);
        fmi3ValueReference vr = VR_M;
        fmi3Int32 v = 0;
        out("get_int32", F(fmi3GetInt32)(c, &vr, 1, &v, 1));
        out("get_after", F(fmi3GetFloat64)(c, &vr, 1, (double[1]){0}, 1));
        out("set_after", set(c, VR_U, 1.0));
        F(fmi3FreeInstance)(c);
        out("freed", 1);
    } else if (!strcmp(s, "not_implemented")) {
        fmi3Instance c = cs("robot", token);
        fmi3ValueReference vr = VR_M;
        fmi3Float32 v = 0;
        out("get_float32", F(fmi3GetFloat32)(c, &vr, 1, &v, 1));
        fmi3Clock clock = 0;
        out("get_clock", F(fmi3GetClock)(c, &vr, 1, &clock));
        size_t nd = 0;
        out("variable_dependencies", F(fmi3GetNumberOfVariableDependencies)(c, VR_X, &nd));
        out("evaluate_discrete_states", F(fmi3EvaluateDiscreteStates)(c));
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "scheduled_execution")) {
        fmi3Instance c = F(fmi3InstantiateScheduledExecution)("se", token, resources, fmi3False, fmi3False,
                                                              NULL, logger, NULL, NULL, NULL);
        out("scheduled_instantiated", c != NULL);
    } else if (!strcmp(s, "null_instance")) {
        out("set_null", set(NULL, VR_U, 1.0));
        out("step_null", step(NULL, 0.0, 0.01));
        F(fmi3FreeInstance)(NULL);
        out("free_null", 0);
    } else if (!strcmp(s, "null_arguments")) {
        fmi3Instance c = cs("robot", token);
        out("debug_logging_null_categories", F(fmi3SetDebugLogging)(c, fmi3True, 2, NULL));
        out("number_of_states_null", F(fmi3GetNumberOfContinuousStates)(c, NULL));
        out("get_null_values", F(fmi3GetFloat64)(c, &VR_M, 1, NULL, 1));
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "values_count")) {
        /* nValues differs from nValueReferences (all variables are scalars: they must be equal) */
        fmi3Instance c = cs("robot", token);
        double v[4] = {-1, -1, -1, -1};
        fmi3ValueReference vr = VR_M;
        out("get_more_values", F(fmi3GetFloat64)(c, &vr, 1, v, 4));
        outd("value_1", v[1]);
        out("set_fewer_values", F(fmi3SetFloat64)(c, (fmi3ValueReference[2]){VR_U, VR_M}, 2, v, 1));
        outd("mass_after", get(c, VR_M));
        out("get_after", F(fmi3GetFloat64)(c, &vr, 1, v, 1));
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "latin1_string")) {
        fmi3Instance c = cs("robot", token);
        fmi3ValueReference vr = VR_MSG;
        fmi3String v = "caf\xe9";
        out("set_latin1", F(fmi3SetString)(c, &vr, 1, &v, 1));
        out("set_after", set(c, VR_U, 1.0));
        F(fmi3FreeInstance)(c);
        out("freed", 1);
    } else if (!strcmp(s, "bad_name")) {
        fmi3Instance c = cs("rob\xe9t", token);
        out("bad_name_instantiated", c != NULL);
        if (c) F(fmi3FreeInstance)(c);
        c = cs(NULL, token);
        out("null_name_instantiated", c != NULL);
        if (c) F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "no_logger")) {
        /* FMI 3.0 lets logMessage be NULL */
        fmi3Instance c = F(fmi3InstantiateCoSimulation)("robot", token, resources, fmi3False, fmi3False,
                                                        fmi3False, fmi3False, NULL, 0, NULL, NULL, NULL);
        out("instantiated", c != NULL);
        out("set_mass", set(c, VR_M, -1.0));
        F(fmi3FreeInstance)(c);
        out("freed", 1);
    } else if (!strcmp(s, "odd_resources")) {
        /* a resource path that is not this FMU's resources folder */
        snprintf(resources, sizeof resources, "/tmp/");
        fmi3Instance c = cs("robot", token);
        out("tmp_instantiated", c != NULL);
        if (c) F(fmi3FreeInstance)(c);
        snprintf(resources, sizeof resources, "file://%s/resources/", argv[1]);
        c = cs("robot", token);
        out("uri_instantiated", c != NULL);
        if (c) F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "model_exchange")) {
        /* model exchange through its modes, with wrong sizes and calls of the other interface */
        fmi3Instance m = me("me");
        size_t n = 0, ni = 0;
        out("number_of_states", F(fmi3GetNumberOfContinuousStates)(m, &n));
        out("n_states", (long)n);
        out("number_of_indicators", F(fmi3GetNumberOfEventIndicators)(m, &ni));
        out("n_indicators", (long)ni);
        out("set_torque", set(m, VR_U, 1.0));
        out("init", init(m));
        fmi3Boolean flags[5] = {1, 1, 1, 1, 1};
        fmi3Float64 next = -1;
        out("update", F(fmi3UpdateDiscreteStates)(m, &flags[0], &flags[1], &flags[2], &flags[3], &flags[4], &next));
        out("need_update", flags[0]);
        out("terminate_flag", flags[1]);
        out("set_states_in_event_mode_9", F(fmi3SetContinuousStates)(m, (double[10]){0}, 9));
        out("continuous", F(fmi3EnterContinuousTimeMode)(m));
        out("update_in_continuous", F(fmi3UpdateDiscreteStates)(m, &flags[0], &flags[1], &flags[2], &flags[3], &flags[4], &next));
        double x[10], dx[10], z[5];
        out("get_states", F(fmi3GetContinuousStates)(m, x, 10));
        out("set_time", F(fmi3SetTime)(m, 0.1));
        out("set_states", F(fmi3SetContinuousStates)(m, x, 10));
        out("derivatives", F(fmi3GetContinuousStateDerivatives)(m, dx, 10));
        out("derivatives_11", F(fmi3GetContinuousStateDerivatives)(m, dx, 11));
        double nan_states[10];
        for (int k = 0; k < 10; k++) nan_states[k] = x[k];
        nan_states[3] = 0.0 / 0.0;
        out("set_nan_state", F(fmi3SetContinuousStates)(m, nan_states, 10));
        double kept[10];
        F(fmi3GetContinuousStates)(m, kept, 10);
        out("states_kept", memcmp(kept, x, sizeof x) == 0);
        out("indicators", F(fmi3GetEventIndicators)(m, z, 5));
        outd("f_n1", z[0]);
        out("indicators_4", F(fmi3GetEventIndicators)(m, z, 4));
        fmi3Boolean enter = 1, stop = 1;
        out("completed", F(fmi3CompletedIntegratorStep)(m, fmi3True, &enter, &stop));
        out("enter_event_flag", enter);
        out("do_step_in_me", step(m, 0.0, 0.01));
        out("enter_event", F(fmi3EnterEventMode)(m));
        out("enter_event_again", F(fmi3EnterEventMode)(m));
        out("terminate", F(fmi3Terminate)(m));
        out("derivatives_terminated", F(fmi3GetContinuousStateDerivatives)(m, dx, 10));
        F(fmi3FreeInstance)(m);
    } else if (!strcmp(s, "reload")) {
        /* a host that unloads the FMU after a run and loads it again (three runs) */
        for (int k = 0; k < 3; k++) {
            fmi3Instance c = cs("robot", token);
            set(c, VR_U, 1.0);
            init(c);
            int worst = 0;
            for (int j = 0; j < 50; j++) {
                int st = step(c, 0.01 * j, 0.01);
                if (st > worst) worst = st;
            }
            char key[32];
            snprintf(key, sizeof key, "steps_%d", k);
            out(key, worst);
            snprintf(key, sizeof key, "x_%d", k);
            outd(key, get(c, VR_X));
            F(fmi3Terminate)(c);
            F(fmi3FreeInstance)(c);
            dlclose(lib);
            lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
            if (!lib) { fprintf(stderr, "cannot load %s again: %s\n", path, dlerror()); return 3; }
        }
    } else if (!strcmp(s, "sequence")) {
        sequence(argc > 8 ? argv[8] : "");
    } else if (!strcmp(s, "threads")) {
        shared = cs("robot", token);
        pthread_t a, b;
        pthread_create(&a, NULL, caller, NULL);
        pthread_create(&b, NULL, caller, (void *)1);
        pthread_join(a, NULL);
        pthread_join(b, NULL);
        out("valid_calls_not_ok", wrong_status[0]);
        out("refused_calls_not_error", wrong_status[1]);
        outd("torque", get(shared, VR_U));
        outd("mass", get(shared, VR_M));
        F(fmi3FreeInstance)(shared);
    } else if (!strcmp(s, "state_reuse_memory")) {
        /* fmi3GetFMUState into the same state 5000 times (after 500 to settle the allocator) */
        fmi3Instance c = cs("robot", token);
        init(c);
        step(c, 0.0, 0.01);
        fmi3FMUState st = NULL;
        for (int k = 0; k < 500; k++) F(fmi3GetFMUState)(c, &st);
        long before = rss_kb();
        int worst = 0;
        for (int k = 0; k < 5000; k++) {
            int status = F(fmi3GetFMUState)(c, &st);
            if (status > worst) worst = status;
        }
        out("calls", 5000);
        out("status", worst);
        out("growth_kb", rss_kb() - before);
        F(fmi3FreeFMUState)(c, &st);
        F(fmi3FreeInstance)(c);
    } else if (!strcmp(s, "run")) {
        /* a plain run: 100 steps of 10 ms with 1 N.m on wheel 1 */
        fmi3Instance c = cs("robot", token);
        out("instantiated", c != NULL);
        out("set", set(c, VR_U, 1.0));
        out("init", init(c));
        int worst = 0;
        for (int k = 0; k < 100; k++) {
            int st = step(c, 0.01 * k, 0.01);
            if (st > worst) worst = st;
        }
        out("steps", worst);
        outd("x", get(c, VR_X));
        out("terminate", F(fmi3Terminate)(c));
        F(fmi3FreeInstance)(c);
    } else {
        fprintf(stderr, "unknown scenario %s\n", s);
        return 2;
    }
    out("end", 1);
    return 0;
}
