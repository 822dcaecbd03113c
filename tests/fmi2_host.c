/* A minimal FMI 2.0 co-simulation host in C, as a user of another tool would write one.

   fmi2_host UNZIPDIR[,UNZIPDIR...] MODEL_IDENTIFIER STEPS_CSV OUT_CSV INPUT_VRS OUTPUT_VRS
             [INSTANCES [CYCLES [ATEXIT_FILE]]]

   STEPS_CSV: a header line, then one row per communication step: t, h, one value per input.
   INPUT_VRS, OUTPUT_VRS: comma-separated value references.
   Each of CYCLES times the binary is loaded, INSTANCES instances run the steps side by side
   (interleaved), are freed, and the binary is unloaded; with several UNZIPDIRs (copies of one
   FMU unpacked in several folders, as a host that unpacks per run has them) cycle k loads the
   copy k modulo their number, and after each cycle the host writes to stderr how many files
   of FMU binaries are still mapped ("mapped FMU binaries after cycle K: N"). OUT_CSV gets, for every cycle and
   instance, one row per step: cycle, instance, t + h, then the outputs.
   ATEXIT_FILE, if given, is written by an atexit handler registered first: it proves that the
   host's own exit handlers still run after the FMU's.
   Exit status: 0 when every call returned fmi2OK, 2 on a bad call, 3 on a load failure. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_VARS 64
#define MAX_INSTANCES 8
#define MAX_DIRS 64

/* How many different files under a binaries/linux64 folder this process has mapped. */
static int mapped_fmu_binaries(void) {
    FILE *f = fopen("/proc/self/maps", "r");
    if (!f) return -1;
    static char seen[256][1024];
    int n = 0;
    char line[2048];
    while (fgets(line, sizeof line, f)) {
        char *path = strchr(line, '/');
        if (!path || !strstr(path, "/binaries/linux64/")) continue;
        path[strcspn(path, "\n")] = 0;
        int known = 0;
        for (int i = 0; i < n && !known; i++) known = strcmp(seen[i], path) == 0;
        if (!known && n < 256) snprintf(seen[n++], sizeof seen[0], "%s", path);
    }
    fclose(f);
    return n;
}

static const char *atexit_file = NULL;

static void write_atexit_file(void) {
    FILE *f = fopen(atexit_file, "w");
    if (f) {
        fputs("the host's atexit handler ran\n", f);
        fclose(f);
    }
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] status %d %s: ", name ? name : "?", (int)status, category ? category : "");
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

static int parse_vrs(const char *text, fmi2ValueReference *vrs) {
    int n = 0;
    const char *p = text;
    while (*p && n < MAX_VARS) {
        vrs[n++] = (fmi2ValueReference)strtoul(p, (char **)&p, 10);
        if (*p == ',') p++;
    }
    return n;
}

#define LOAD(name)                                                                    \
    fmi2##name##TYPE *name = (fmi2##name##TYPE *)dlsym(lib, "fmi2" #name);            \
    if (!name) { fprintf(stderr, "no symbol fmi2" #name "\n"); return 3; }

#define CHECK(call)                                                                   \
    do {                                                                              \
        fmi2Status s_ = (call);                                                       \
        if (s_ != fmi2OK) { fprintf(stderr, "%s returned %d\n", #call, (int)s_); return 2; } \
    } while (0)

int main(int argc, char **argv) {
    if (argc < 7) {
        fprintf(stderr, "usage: %s UNZIPDIR MODEL_IDENTIFIER STEPS_CSV OUT_CSV INPUT_VRS "
                        "OUTPUT_VRS [INSTANCES [CYCLES [ATEXIT_FILE]]]\n", argv[0]);
        return 2;
    }
    const char *model = argv[2];
    char dir_list[8192], *dirs[MAX_DIRS];
    int n_dirs = 0;
    snprintf(dir_list, sizeof dir_list, "%s", argv[1]);
    for (char *d = strtok(dir_list, ","); d && n_dirs < MAX_DIRS; d = strtok(NULL, ",")) dirs[n_dirs++] = d;
    if (n_dirs == 0) return 2;
    int instances = argc > 7 ? atoi(argv[7]) : 1, cycles = argc > 8 ? atoi(argv[8]) : 1;
    if (argc > 9) {
        atexit_file = argv[9];
        atexit(write_atexit_file);
    }
    if (instances < 1 || instances > MAX_INSTANCES) return 2;
    fmi2ValueReference in_vrs[MAX_VARS], out_vrs[MAX_VARS];
    int n_in = parse_vrs(argv[5], in_vrs), n_out = parse_vrs(argv[6], out_vrs);

    /* the steps */
    FILE *steps = fopen(argv[3], "r");
    if (!steps) { perror(argv[3]); return 2; }
    char line[4096];
    if (!fgets(line, sizeof line, steps)) return 2;            /* header */
    int n_steps = 0, capacity = 1024;
    double *rows = malloc(sizeof(double) * (2 + n_in) * capacity);
    while (fgets(line, sizeof line, steps)) {
        if (n_steps == capacity) {
            capacity *= 2;
            rows = realloc(rows, sizeof(double) * (2 + n_in) * capacity);
        }
        char *p = line;
        for (int j = 0; j < 2 + n_in; j++) {
            rows[n_steps * (2 + n_in) + j] = strtod(p, &p);
            if (*p == ',') p++;
        }
        n_steps++;
    }
    fclose(steps);

    FILE *out = fopen(argv[4], "w");
    if (!out) { perror(argv[4]); return 2; }

    for (int cycle = 0; cycle < cycles; cycle++) {
        char binary[4096], resources[4096];
        const char *dir = dirs[cycle % n_dirs];
        snprintf(binary, sizeof binary, "%s/binaries/linux64/%s.so", dir, model);
        snprintf(resources, sizeof resources, "file://%s/resources", dir);
        void *lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
        if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 3; }
        LOAD(Instantiate) LOAD(SetupExperiment) LOAD(EnterInitializationMode)
        LOAD(ExitInitializationMode) LOAD(SetReal) LOAD(GetReal) LOAD(DoStep)
        LOAD(Terminate) LOAD(FreeInstance)
        fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
        char guid[256] = "", md_path[4200];          /* the GUID, from the FMU's modelDescription.xml */
        snprintf(md_path, sizeof md_path, "%s/modelDescription.xml", dir);
        FILE *md = fopen(md_path, "r");
        if (md) {
            static char text[65536];
            size_t got = fread(text, 1, sizeof text - 1, md);
            text[got] = 0;
            fclose(md);
            char *g = strstr(text, " guid=\"");
            if (g) sscanf(g + 7, "%255[^\"]", guid);
        }
        fmi2Component c[MAX_INSTANCES];
        for (int i = 0; i < instances; i++) {
            char name[32];
            snprintf(name, sizeof name, "robot%d", i);
            c[i] = Instantiate(name, fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2True);
            if (!c[i]) { fprintf(stderr, "fmi2Instantiate returned NULL\n"); return 2; }
            CHECK(SetupExperiment(c[i], fmi2False, 0.0, rows[0], fmi2False, 0.0));
            CHECK(EnterInitializationMode(c[i]));
            CHECK(ExitInitializationMode(c[i]));
        }
        double values[MAX_VARS];
        for (int k = 0; k < n_steps; k++) {
            double *row = rows + k * (2 + n_in);
            for (int i = 0; i < instances; i++) {
                CHECK(SetReal(c[i], in_vrs, n_in, row + 2));
                CHECK(DoStep(c[i], row[0], row[1], fmi2True));
                CHECK(GetReal(c[i], out_vrs, n_out, values));
                fprintf(out, "%d,%d,%.17g", cycle, i, row[0] + row[1]);
                for (int j = 0; j < n_out; j++) fprintf(out, ",%.17g", values[j]);
                fputc('\n', out);
            }
        }
        for (int i = 0; i < instances; i++) {
            CHECK(Terminate(c[i]));
            FreeInstance(c[i]);
        }
        dlclose(lib);
        if (n_dirs > 1) fprintf(stderr, "mapped FMU binaries after cycle %d: %d\n", cycle, mapped_fmu_binaries());
    }
    fclose(out);
    free(rows);
    return 0;
}
