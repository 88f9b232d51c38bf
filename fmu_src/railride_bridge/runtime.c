/* The FMU's runtime: the process in which the model runs, started by loader.c for each instance.
 *
 * usage: <model>_runtime PYTHON_LIBRARY PYTHON_HOME BRIDGE_MODULE [MODULE_PATH ...], with the
 * socket to the host on descriptor 3 and the shared memory on descriptor 4 (bridge.h).
 *
 * It loads the Python library, starts an isolated interpreter (home and module search path as
 * given, no site, no bytecode written, UTF-8, no environment variables read, no signal
 * handlers) and hands the socket to BRIDGE_MODULE.server.main, which serves the host until the
 * socket closes. Where Python cannot start it reads the host's first request and answers it
 * with the reason, so that the host's fmi2Instantiate can say it.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "bridge.h"

/* PyStatus_Exception is a function of the library, which this program does not link */
#define FAILED(status) ((status)._type != 0)

static void put(unsigned char *buf, size_t *at, const void *data, size_t n) {
    memcpy(buf + *at, data, n);
    *at += n;
}

/* answer the host's first request with fmi2Error and one message, then exit */
static void refuse(const char *format, ...) {
    char text[8192], message[8300];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    snprintf(message, sizeof message, "fmi2Instantiate: the FMU's runtime cannot start: %s", text);
    uint32_t length;
    unsigned char discard[4096];
    if (recv(BRIDGE_SOCKET_FD, &length, 4, MSG_WAITALL) == 4)
        while (length) {
            ssize_t k = recv(BRIDGE_SOCKET_FD, discard, length < sizeof discard ? length : sizeof discard, 0);
            if (k <= 0) break;
            length -= (uint32_t)k;
        }
    static const char category[] = "logStatusError";
    uint32_t n_category = sizeof category - 1, n_message = (uint32_t)strlen(message);
    size_t size = 4 + REPLY_HEAD + 12 + n_category + n_message, at = 0;
    unsigned char *reply = malloc(size);
    if (reply) {
        uint32_t body = (uint32_t)(size - 4), state = STATE_INSTANTIATED, one = 1;
        int32_t status = 3; /* fmi2Error */
        double time = 0.0;
        put(reply, &at, &body, 4);
        put(reply, &at, &status, 4);
        put(reply, &at, &state, 4);
        put(reply, &at, &time, 8);
        put(reply, &at, &one, 4);
        put(reply, &at, &status, 4);
        put(reply, &at, &n_category, 4);
        put(reply, &at, category, n_category);
        put(reply, &at, &n_message, 4);
        put(reply, &at, message, n_message);
        send(BRIDGE_SOCKET_FD, reply, size, MSG_NOSIGNAL);
    }
    _exit(1);
}

/* name_, the function of the Python library with the declaration of Python.h */
#define SYMBOL(name)                                                                    \
    __typeof__(name) *name##_ = (__typeof__(name) *)dlsym(python, #name);               \
    if (!name##_) refuse("%s has no %s (not a Python %d.%d library)", argv[1], #name,   \
                         PY_MAJOR_VERSION, PY_MINOR_VERSION);

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s PYTHON_LIBRARY PYTHON_HOME BRIDGE_MODULE [MODULE_PATH ...]\n"
                "(started by the FMU's binary, not by hand)\n", argv[0]);
        return 2;
    }
    void *python = dlopen(argv[1], RTLD_NOW | RTLD_GLOBAL);
    if (!python) refuse("%s", dlerror());
    SYMBOL(PyPreConfig_InitIsolatedConfig)
    SYMBOL(Py_PreInitialize)
    SYMBOL(PyConfig_InitIsolatedConfig)
    SYMBOL(PyConfig_SetBytesString)
    SYMBOL(PyWideStringList_Append)
    SYMBOL(Py_DecodeLocale)
    SYMBOL(Py_InitializeFromConfig)
    SYMBOL(PyRun_SimpleString)

    PyPreConfig pre;
    PyPreConfig_InitIsolatedConfig_(&pre);
    pre.utf8_mode = 1;
    PyStatus status = Py_PreInitialize_(&pre);
    if (FAILED(status)) refuse("Python's pre-initialisation failed: %s", status.err_msg);

    PyConfig config;
    PyConfig_InitIsolatedConfig_(&config);
    config.install_signal_handlers = 0;
    config.site_import = 0;
    config.write_bytecode = 0;
    config.user_site_directory = 0;
    config.faulthandler = 0;
    status = PyConfig_SetBytesString_(&config, &config.home, argv[2]);
    config.module_search_paths_set = 1;
    for (int i = 4; i < argc && !FAILED(status); i++) {
        wchar_t *path = Py_DecodeLocale_(argv[i], NULL);
        if (!path) refuse("cannot decode the module path %s", argv[i]);
        status = PyWideStringList_Append_(&config.module_search_paths, path);
    }
    if (!FAILED(status)) status = Py_InitializeFromConfig_(&config);
    if (FAILED(status))
        refuse("Python (home %s) did not start: %s", argv[2],
               status.err_msg ? status.err_msg : "unknown error");
    char code[1024];
    snprintf(code, sizeof code, "import %s.server\n%s.server.main()\n", argv[3], argv[3]);
    PyRun_SimpleString_(code); /* returns only if the server could not be imported */
    refuse("cannot import %s.server (a damaged FMU: extract it again); Python's message is on "
           "the standard error", argv[3]);
    return 1;
}
