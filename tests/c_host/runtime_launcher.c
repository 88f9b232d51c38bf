/* The simplest stand-in for the FMU's launcher (tests/test_runtime.py): start the bundled
 * Python from the FMU's resources alone and run one script.
 *
 *   runtime_launcher LIBPYTHON HOME SCRIPT N PRELOAD_1..PRELOAD_N PATH...
 *
 * dlopens the N bundled non-glibc libraries (RTLD_GLOBAL, so that the extension modules
 * needing them find them by soname) and LIBPYTHON, then starts an isolated interpreter:
 * home HOME, module_search_paths the PATHs, no site, no bytecode writing, UTF-8 mode, no
 * signal handlers. Exits with the script's status (0 ok, 1 an exception), 2 when Python
 * cannot be loaded or started. Compiled against the building Python's headers, linked with
 * -ldl only: the Python API is looked up with dlsym.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#define LOOKUP(handle, name)                                                     \
    __typeof__(&name) name##_ = (__typeof__(&name))dlsym(handle, #name);         \
    if (!name##_) { fprintf(stderr, "no %s in libpython\n", #name); return 2; }

static int failed(PyStatus status, const char *what) {
    if (status._type != 0) {
        fprintf(stderr, "%s failed: %s\n", what, status.err_msg ? status.err_msg : "?");
        return 1;
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: %s LIBPYTHON HOME SCRIPT N PRELOAD... PATH...\n", argv[0]);
        return 2;
    }
    int n_preload = atoi(argv[4]);
    for (int i = 0; i < n_preload; i++) {
        if (!dlopen(argv[5 + i], RTLD_NOW | RTLD_GLOBAL)) {
            fprintf(stderr, "cannot preload %s: %s\n", argv[5 + i], dlerror());
            return 2;
        }
    }
    void *python = dlopen(argv[1], RTLD_NOW | RTLD_GLOBAL);
    if (!python) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], dlerror());
        return 2;
    }
    LOOKUP(python, PyConfig_InitIsolatedConfig)
    LOOKUP(python, PyConfig_SetBytesString)
    LOOKUP(python, Py_DecodeLocale)
    LOOKUP(python, PyWideStringList_Append)
    LOOKUP(python, Py_InitializeFromConfig)
    LOOKUP(python, PyConfig_Clear)
    LOOKUP(python, PyRun_SimpleFileExFlags)
    LOOKUP(python, PyPreConfig_InitIsolatedConfig)
    LOOKUP(python, Py_PreInitialize)

    PyPreConfig preconfig;
    PyPreConfig_InitIsolatedConfig_(&preconfig);
    preconfig.utf8_mode = 1;
    if (failed(Py_PreInitialize_(&preconfig), "Py_PreInitialize"))
        return 2;
    PyConfig config;
    PyConfig_InitIsolatedConfig_(&config);
    config.site_import = 0;
    config.write_bytecode = 0;
    config.install_signal_handlers = 0;
    config.module_search_paths_set = 1;
    for (int i = 5 + n_preload; i < argc; i++) {
        wchar_t *path = Py_DecodeLocale_(argv[i], NULL);
        if (!path || failed(PyWideStringList_Append_(&config.module_search_paths, path), "path"))
            return 2;
    }
    if (failed(PyConfig_SetBytesString_(&config, &config.home, argv[2]), "home") ||
        failed(PyConfig_SetBytesString_(&config, &config.program_name, "runtime_launcher"),
               "program_name") ||
        failed(Py_InitializeFromConfig_(&config), "Py_InitializeFromConfig"))
        return 2;
    PyConfig_Clear_(&config);
    FILE *script = fopen(argv[3], "r");
    if (!script) {
        perror(argv[3]);
        return 2;
    }
    return PyRun_SimpleFileExFlags_(script, argv[3], 1, NULL) == 0 ? 0 : 1;
}
