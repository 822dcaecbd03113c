/* Linked into an FMU's binary at build time (wcr/fmi/build.py: make_self_loading, with
   patchelf --add-needed): sets the home of the interpreter that pythonfmu's binary starts in a
   host that is not Python, before it starts.

   Without it an embedded interpreter takes its home from the first `python3` on PATH, so in a
   clean environment whose PATH starts with another Python it loads that Python's standard
   library and instantiation fails ("No module named 'math'").

   The home is, in this order: PYTHONHOME if set (Python reads it itself: nothing is done here),
   WCR_PYTHONHOME (another interpreter of the same version, e.g. on another machine), the home of
   the Python that built the FMU (WCR_BUILT_HOME, compiled in) if its standard library is still
   there (WCR_BUILT_STDLIB_OS, its os.py) and the home passes the trust check of
   wcr/fmi/host_env.py (trusted_folder): the folder and every folder above it (symlinks resolved)
   owned by this user or root and not writable by group or others (a root-owned sticky folder
   above it is fine). A compiled-in home that fails it is not used, with the reason on stderr
   (there is no FMI logger yet; the slave's Python, if it starts, then finds no packages and
   fmi2Instantiate fails naming the fix). In a Python host nothing is done. */
#define _GNU_SOURCE
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <wchar.h>

extern int Py_IsInitialized(void);
extern void Py_SetPythonHome(const wchar_t *home);
extern wchar_t *Py_DecodeLocale(const char *arg, size_t *size);

/* 1 if `folder` passes the trust check (see above), else 0 with the reason in `why`. */
static int trusted_folder(const char *folder, char *why, size_t size) {
    char real[PATH_MAX];
    if (!realpath(folder, real)) {
        snprintf(why, size, "%s cannot be resolved", folder);
        return 0;
    }
    uid_t uid = getuid();
    for (int first = 1;; first = 0) {
        struct stat st;
        if (stat(real, &st) != 0 || !S_ISDIR(st.st_mode)) {
            snprintf(why, size, "%s is not a folder", real);
            return 0;
        }
        if (st.st_uid != uid && st.st_uid != 0) {
            snprintf(why, size, "%s belongs to another user (uid %u)", real, (unsigned)st.st_uid);
            return 0;
        }
        if ((st.st_mode & 022) && !(!first && st.st_uid == 0 && (st.st_mode & S_ISVTX))) {
            snprintf(why, size, "%s is writable by group or others (mode %o)", real,
                     (unsigned)(st.st_mode & 07777));
            return 0;
        }
        if (strcmp(real, "/") == 0) return 1;
        char *slash = strrchr(real, '/');
        if (slash == real) slash[1] = 0;
        else *slash = 0;
    }
}

__attribute__((constructor)) static void wcr_set_python_home(void) {
    if (Py_IsInitialized() || getenv("PYTHONHOME")) return;
    const char *home = getenv("WCR_PYTHONHOME");
    if (!home || !*home) {
        if (access(WCR_BUILT_STDLIB_OS, R_OK) != 0) return;   /* another machine: Python's own search */
        char why[PATH_MAX + 128];
        if (!trusted_folder(WCR_BUILT_HOME, why, sizeof why)) {
            fprintf(stderr, "wcr: the FMU's recorded Python home %s is not used: %s (set "
                    "WCR_PYTHONHOME or PYTHONHOME to a trusted Python, or make it yours and not "
                    "writable by others)\n", WCR_BUILT_HOME, why);
            return;
        }
        home = WCR_BUILT_HOME;
    }
    wchar_t *wide = Py_DecodeLocale(home, NULL);   /* kept: Python reads it at Py_Initialize */
    if (wide) Py_SetPythonHome(wide);
}
