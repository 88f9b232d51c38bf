/* A minimal FMI 2.0 co-simulation master in C, to check the FMU as C hosts use it.
 *
 * usage: rail_host UNZIPPED_FMU_DIR GUID COMMAND...
 *
 * The FMU is instantiated first, then the commands run in order. Options before the commands:
 *   logging=on           debug logging on (off without it)
 *   null-ok              an fmi2Instantiate that returns NULL prints "fmi2Instantiate NULL" on
 *                        stdout and the host exits 0, as a host that handles the failure does
 * Commands:
 *   init                 fmi2SetupExperiment(start 0), fmi2EnterInitializationMode,
 *                        fmi2ExitInitializationMode
 *   setup | enter | exit-init   one of these three
 *   set:VR:X  seti:VR:N  fmi2SetReal / fmi2SetInteger of one variable
 *   get:VR               fmi2GetReal of one variable (prints "value VR X")
 *   step:T:H             fmi2DoStep(T, H)
 *   run:N:H:VR,VR,...    N steps of H from the current time (start + k H), printing a row
 *                        "T,X,..." of the given Reals after each; stops at the first failure
 *   terminate | free     fmi2Terminate / fmi2FreeInstance
 * Every call prints "NAME STATUS" (the FMI status number) on stdout; the logger prints
 * "[STATUS CATEGORY] MESSAGE" on stderr. The exit code is 0 after the last command (whether
 * or not "free" was among them: a host may exit without freeing), 1 if a run failed or the
 * FMU could not be instantiated (0 with null-ok), 2 for bad usage.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    char text[8192];
    va_list args;
    (void)env;
    (void)name;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    fprintf(stderr, "[%d %s] %s\n", (int)status, category ? category : "(null)", text);
}

#define LOAD(name)                                              \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);         \
    if (!name) {                                                \
        fprintf(stderr, "missing %s\n", #name);                 \
        return 2;                                               \
    }

static int report(const char *name, fmi2Status status) {
    printf("%s %d\n", name, (int)status);
    fflush(stdout);
    return status;
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s DIR GUID COMMAND...\n", argv[0]);
        return 2;
    }
    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/RailVehicle.so", argv[1]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 2;
    }
    LOAD(fmi2Instantiate);
    LOAD(fmi2SetupExperiment);
    LOAD(fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationMode);
    LOAD(fmi2SetReal);
    LOAD(fmi2SetInteger);
    LOAD(fmi2GetReal);
    LOAD(fmi2DoStep);
    LOAD(fmi2Terminate);
    LOAD(fmi2FreeInstance);

    int first = 3, null_ok = 0;
    fmi2Boolean logging = fmi2False;
    for (; first < argc; first++) {
        if (!strcmp(argv[first], "logging=on"))
            logging = fmi2True;
        else if (!strcmp(argv[first], "null-ok"))
            null_ok = 1;
        else
            break;
    }
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("car", fmi2CoSimulation, argv[2], uri, &callbacks,
                                      fmi2False, logging);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        if (null_ok) printf("fmi2Instantiate NULL\n");
        return null_ok ? 0 : 1;
    }
    double now = 0.0;
    for (int a = first; a < argc; a++) {
        const char *cmd = argv[a];
        unsigned vr;
        double x, h;
        int n;
        char list[2048];
        if (!strcmp(cmd, "init")) {
            report("fmi2SetupExperiment", fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0));
            report("fmi2EnterInitializationMode", fmi2EnterInitializationMode(c));
            report("fmi2ExitInitializationMode", fmi2ExitInitializationMode(c));
        } else if (!strcmp(cmd, "setup")) {
            report("fmi2SetupExperiment", fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0));
        } else if (!strcmp(cmd, "enter")) {
            report("fmi2EnterInitializationMode", fmi2EnterInitializationMode(c));
        } else if (!strcmp(cmd, "exit-init")) {
            report("fmi2ExitInitializationMode", fmi2ExitInitializationMode(c));
        } else if (sscanf(cmd, "set:%u:%lf", &vr, &x) == 2) {
            fmi2ValueReference r = vr;
            report("fmi2SetReal", fmi2SetReal(c, &r, 1, &x));
        } else if (sscanf(cmd, "seti:%u:%d", &vr, &n) == 2) {
            fmi2ValueReference r = vr;
            fmi2Integer v = n;
            report("fmi2SetInteger", fmi2SetInteger(c, &r, 1, &v));
        } else if (sscanf(cmd, "get:%u", &vr) == 1) {
            fmi2ValueReference r = vr;
            fmi2Real v = 0;
            fmi2Status s = fmi2GetReal(c, &r, 1, &v);
            if (s <= fmi2Warning) printf("value %u %.17g\n", vr, v);
            report("fmi2GetReal", s);
        } else if (sscanf(cmd, "step:%lf:%lf", &x, &h) == 2) {
            if (report("fmi2DoStep", fmi2DoStep(c, x, h, fmi2True)) <= fmi2Warning) now = x + h;
        } else if (sscanf(cmd, "run:%d:%lf:%2047s", &n, &h, list) == 3) {
            fmi2ValueReference refs[64];
            fmi2Real values[64];
            int m = 0;
            for (char *tok = strtok(list, ","); tok && m < 64; tok = strtok(NULL, ","))
                refs[m++] = (fmi2ValueReference)strtoul(tok, NULL, 10);
            double start = now;
            for (int k = 0; k < n; k++) {
                /* time as start + k h, never accumulated */
                fmi2Status s = fmi2DoStep(c, start + k * h, h, fmi2True);
                if (s > fmi2Warning) return report("fmi2DoStep", s) ? 1 : 1;
                s = fmi2GetReal(c, refs, (size_t)m, values);
                if (s > fmi2Warning) return report("fmi2GetReal", s) ? 1 : 1;
                now = start + (k + 1) * h;
                printf("%.17g", now);
                for (int i = 0; i < m; i++) printf(",%.17g", values[i]);
                printf("\n");
            }
            report("run", fmi2OK);
        } else if (!strcmp(cmd, "terminate")) {
            report("fmi2Terminate", fmi2Terminate(c));
        } else if (!strcmp(cmd, "free")) {
            fmi2FreeInstance(c);
            report("fmi2FreeInstance", fmi2OK);
            c = NULL;
            if (a + 1 < argc) {
                fprintf(stderr, "no command after free\n");
                return 2;
            }
        } else {
            fprintf(stderr, "unknown command %s\n", cmd);
            return 2;
        }
    }
    return 0;
}
