/* Linked into an FMU's binary at build time (wcr/fmi/build.py: make_self_loading, with
   patchelf --add-needed): sets the home of the interpreter that pythonfmu's binary starts in a
   host that is not Python, before it starts.

   Without it an embedded interpreter takes its home from the first `python3` on PATH, so in a
   clean environment whose PATH starts with another Python it loads that Python's standard
   library and instantiation fails ("No module named 'math'").

   The home is, in this order: PYTHONHOME if set (Python reads it itself: nothing is done here),
   WCR_PYTHONHOME (another interpreter of the same version, e.g. on another machine), the home of
   the Python that built the FMU (WCR_BUILT_HOME, compiled in) if its standard library is still
   there (WCR_BUILT_STDLIB_OS, its os.py). In a Python host (the interpreter is running already)
   nothing is done. */
#include <stdlib.h>
#include <unistd.h>
#include <wchar.h>

extern int Py_IsInitialized(void);
extern void Py_SetPythonHome(const wchar_t *home);
extern wchar_t *Py_DecodeLocale(const char *arg, size_t *size);

__attribute__((constructor)) static void wcr_set_python_home(void) {
    if (Py_IsInitialized() || getenv("PYTHONHOME")) return;
    const char *home = getenv("WCR_PYTHONHOME");
    if (!home || !*home) {
        if (access(WCR_BUILT_STDLIB_OS, R_OK) != 0) return;   /* another machine: Python's own search */
        home = WCR_BUILT_HOME;
    }
    wchar_t *wide = Py_DecodeLocale(home, NULL);   /* kept: Python reads it at Py_Initialize */
    if (wide) Py_SetPythonHome(wide);
}
