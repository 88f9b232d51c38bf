/* The FMU's binary: FMI 2.0 co-simulation functions with no Python in them.
 *
 * Any host can load this library: it needs only the C library. Each fmi2Instantiate starts the
 * FMU's runtime, <model>_runtime beside this library, as a child process with a socket and a
 * shared memory; the runtime starts the Python that resources/bridge.txt names (the FMU's own,
 * or the building machine's) and runs the model there, so that no Python of the host process
 * is ever touched. The steps are taken here, in C, with the engine the model writes into the
 * shared memory (its discretisation, state and track ahead); fmi2GetReal of the outputs and
 * fmi2SetReal of inputs in step mode are answered here too. Every other FMI call, and a new
 * engine once per block of steps, is one request and one reply on the socket. See __init__.py
 * of this package for the design and bridge.h for the protocol.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <gnu/libc-version.h>

#include "bridge.h"
#include "fmi2Functions.h"

/* tells a process that a mapped FMU binary is this bridge, not pythonfmu's (railride.fmi) */
FMI2_Export const char railride_fmi_bridge[] = "railride FMI bridge";

extern char **environ;

typedef struct {
    char *runtime;        /* "bundled" (the FMU's own Python) or "machine" */
    char *python_library; /* libpython to load; relative paths are in resources/ */
    char *python_home;
    char *python_path[BRIDGE_MAX_PATHS];
    int n_python_path;
    char *library_path;   /* LD_LIBRARY_PATH of the runtime ("" for none) */
    char *glibc;          /* the oldest C library the runtime runs with, e.g. "2.35" */
    char *bridge_module;  /* the Python half of the bridge */
    char *slave_module;   /* the pythonfmu slave script */
    char *slave_class;
    char *guid;           /* the modelDescription's GUID */
} bridge_config;

/* LANES doubles that one instruction computes (SSE2, on any x86-64), and the most lanes of
   sums a product keeps in registers at once (PANEL; 16 SSE registers) */
#define LANES 2
#define PANEL 6
typedef double lanes __attribute__((vector_size(LANES * sizeof(double))));

typedef struct {
    char *name;
    fmi2CallbackFunctions cb;
    pid_t pid;
    int fd;               /* the socket to the runtime; -1 once it has ended */
    int fatal;
    unsigned char *memory;
    size_t memory_size;
    bridge_layout layout;
    double *reals;
    unsigned char *valid;
    bridge_engine *engine;
    uint32_t *output_vrs, *held_vrs;
    double *x, *previous, *held, *phi, *g_prev, *g_next, *g_held, *c, *d_next, *d_held;
    double *ends, *signals;
    uint64_t prepared;       /* the generation of the engine in a_x and a_y; 0: none yet */
    lanes *a_x, *a_y;        /* the engine by columns (engine_prepare) */
    lanes *x_next, *y_next;  /* the state and the outputs a step computes */
    double *w;               /* the inputs of a product, stacked */
    unsigned char *is_input; /* by value reference: a Real input */
    double *last_input;      /* the value last set in step mode, while known[vr] */
    unsigned char *known;
    uint32_t *set_vrs;       /* input values set since the last request */
    double *set_values;
    uint32_t n_set;
    int state;            /* the bridge's state after the last reply */
    double time;          /* its time, advanced by the steps served here [s] */
    uint32_t served;      /* steps served here since the last request */
    unsigned char *buf;   /* the message being built or read */
    size_t len, cap, at;
    char **strings;       /* what fmi2GetString returned last */
    size_t n_strings;
} Instance;

/* -- messages to the host -------------------------------------------------------------------- */

static void log_text(const fmi2CallbackFunctions *cb, fmi2String name, fmi2Status status,
                     const char *category, const char *text) {
    size_t n = strlen(text), j = 0;
    char *escaped = malloc(2 * n + 1); /* the logger's message is a printf format */
    if (!escaped) return;
    for (size_t i = 0; i < n; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    if (cb && cb->logger)
        cb->logger(cb->componentEnvironment, name ? name : "", status, category, escaped);
    else
        fprintf(stderr, "%s: %s\n", name ? name : "FMU", text);
    free(escaped);
}

static void say(const fmi2CallbackFunctions *cb, fmi2String name, fmi2Status status,
                const char *format, ...) {
    char text[8192];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    log_text(cb, name, status, status == fmi2Fatal ? "logStatusFatal" : "logStatusError", text);
}

/* -- resources and configuration --------------------------------------------------------- */

/* file:///a%20b, file:/a, file://localhost/a or a plain absolute path -> /a b */
static char *uri_to_path(const char *uri) {
    if (!uri) return NULL;
    const char *p = uri;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0) p += 9;
            else if (*p != '/') return NULL; /* another host */
        }
    }
    if (*p != '/') return NULL;
    char *path = malloc(strlen(p) + 1), *q = path;
    if (!path) return NULL;
    for (; *p; p++) {
        unsigned hex;
        if (*p == '%' && sscanf(p + 1, "%2x", &hex) == 1) {
            *q++ = (char)hex;
            p += 2;
        } else {
            *q++ = *p;
        }
    }
    while (q > path + 1 && q[-1] == '/') q--;
    *q = '\0';
    return path;
}

/* this library's own path, e.g. .../binaries/linux64/Model.so: the mapping of this function in
   /proc/self/maps (dladdr would tie the library to the C library's version of libdl) */
static int own_path(char *out, size_t size) {
    uintptr_t here = (uintptr_t)&uri_to_path;
    char line[8192];
    int found = -1;
    FILE *maps = fopen("/proc/self/maps", "r");
    if (!maps) return -1;
    while (found && fgets(line, sizeof line, maps)) {
        unsigned long low, high;
        int at = 0;
        if (sscanf(line, "%lx-%lx %*s %*s %*s %*s %n", &low, &high, &at) < 2 || !at) continue;
        if (here < low || here >= high || line[at] != '/') continue;
        line[strcspn(line, "\n")] = '\0';
        char *deleted = strstr(line + at, " (deleted)");
        if (deleted) *deleted = '\0';
        if (!realpath(line + at, out)) snprintf(out, size, "%s", line + at);
        found = 0;
    }
    fclose(maps);
    return found;
}

static char *dup_line(const char *line) {
    size_t n = strcspn(line, "\r\n");
    char *s = malloc(n + 1);
    if (s) {
        memcpy(s, line, n);
        s[n] = '\0';
    }
    return s;
}

/* a path of bridge.txt: relative ones are in the resources folder */
static char *resolve(const char *resources, char *value) {
    if (!value || !value[0] || value[0] == '/') return value;
    char *path = malloc(strlen(resources) + strlen(value) + 2);
    if (path) sprintf(path, "%s/%s", resources, value);
    free(value);
    return path;
}

static void free_config(bridge_config *c) {
    free(c->runtime), free(c->python_library), free(c->python_home), free(c->library_path);
    free(c->glibc);
    free(c->bridge_module), free(c->slave_module), free(c->slave_class), free(c->guid);
    for (int i = 0; i < c->n_python_path; i++) free(c->python_path[i]);
    memset(c, 0, sizeof *c);
}

static int read_config(const char *resources, bridge_config *c, char *error, size_t size) {
    char path[4096], line[8192];
    snprintf(path, sizeof path, "%s/bridge.txt", resources);
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(error, size, "cannot read %s: %s (a damaged FMU: extract it again)", path,
                 strerror(errno));
        return -1;
    }
    memset(c, 0, sizeof *c);
    while (fgets(line, sizeof line, f)) {
        char *value = strchr(line, ' ');
        if (line[0] == '#' || !value) continue;
        *value++ = '\0';
        char **slot = NULL;
        if (!strcmp(line, "runtime")) slot = &c->runtime;
        else if (!strcmp(line, "python_library")) slot = &c->python_library;
        else if (!strcmp(line, "python_home")) slot = &c->python_home;
        else if (!strcmp(line, "library_path")) slot = &c->library_path;
        else if (!strcmp(line, "glibc")) slot = &c->glibc;
        else if (!strcmp(line, "bridge_module")) slot = &c->bridge_module;
        else if (!strcmp(line, "slave_module")) slot = &c->slave_module;
        else if (!strcmp(line, "slave_class")) slot = &c->slave_class;
        else if (!strcmp(line, "guid")) slot = &c->guid;
        else if (!strcmp(line, "python_path") && c->n_python_path < BRIDGE_MAX_PATHS)
            slot = &c->python_path[c->n_python_path++];
        if (slot) {
            free(*slot);
            *slot = dup_line(value);
        }
    }
    fclose(f);
    if (!c->runtime || !c->python_library || !c->python_home || !c->bridge_module ||
        !c->slave_module || !c->slave_class || !c->guid) {
        snprintf(error, size, "%s is incomplete (a damaged FMU: extract it again)", path);
        free_config(c);
        return -1;
    }
    c->python_library = resolve(resources, c->python_library);
    c->python_home = resolve(resources, c->python_home);
    c->library_path = resolve(resources, c->library_path ? c->library_path : strdup(""));
    for (int i = 0; i < c->n_python_path; i++)
        c->python_path[i] = resolve(resources, c->python_path[i]);
    return 0;
}

/* -- messages on the socket -------------------------------------------------------------- */

static int reserve(Instance *in, size_t more) {
    if (in->len + more <= in->cap) return 0;
    size_t cap = in->cap ? in->cap : 4096;
    while (cap < in->len + more) cap *= 2;
    unsigned char *buf = realloc(in->buf, cap);
    if (!buf) return -1;
    in->buf = buf;
    in->cap = cap;
    return 0;
}

static void put(Instance *in, const void *data, size_t n) {
    if (reserve(in, n) == 0) {
        memcpy(in->buf + in->len, data, n);
        in->len += n;
    }
}

static void put_u32(Instance *in, uint32_t v) { put(in, &v, 4); }
static void put_i32(Instance *in, int32_t v) { put(in, &v, 4); }
static void put_f64(Instance *in, double v) { put(in, &v, 8); }
static void put_str(Instance *in, const char *s) {
    uint32_t n = (uint32_t)strlen(s ? s : "");
    put_u32(in, n);
    put(in, s ? s : "", n);
}

/* start a request: length (filled in by call), op, the steps served here and their time, the
   inputs set here */
static void begin(Instance *in, enum bridge_op op) {
    in->len = 0;
    put_u32(in, 0);
    put_u32(in, op);
    put_u32(in, in->served);
    put_f64(in, in->time);
    put_u32(in, in->n_set);
    for (uint32_t i = 0; i < in->n_set; i++) {
        put_u32(in, in->set_vrs[i]);
        put_f64(in, in->set_values[i]);
    }
    in->n_set = 0;
}

static const void *take(Instance *in, size_t n) {
    if (in->at + n > in->len) return NULL;
    const void *p = in->buf + in->at;
    in->at += n;
    return p;
}

static uint32_t take_u32(Instance *in) {
    const void *p = take(in, 4);
    uint32_t v = 0;
    if (p) memcpy(&v, p, 4);
    return v;
}

static double take_f64(Instance *in) {
    const void *p = take(in, 8);
    double v = NAN;
    if (p) memcpy(&v, p, 8);
    return v;
}

/* a string of the reply, as a new NUL-terminated copy */
static char *take_str(Instance *in) {
    uint32_t n = take_u32(in);
    const char *p = take(in, n);
    if (!p) return NULL;
    char *s = malloc(n + 1);
    if (s) {
        memcpy(s, p, n);
        s[n] = '\0';
    }
    return s;
}

static int write_all(int fd, const unsigned char *p, size_t n) {
    while (n) {
        ssize_t k = send(fd, p, n, MSG_NOSIGNAL);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return -1;
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

static int read_all(int fd, unsigned char *p, size_t n) {
    while (n) {
        ssize_t k = recv(fd, p, n, 0);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) return -1;
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

/* how the runtime ended, for the message; reaps it */
static void describe_end(Instance *in, char *text, size_t size) {
    int status = 0;
    pid_t got = 0;
    for (int i = 0; i < 200 && (got = waitpid(in->pid, &status, WNOHANG)) == 0; i++) {
        struct timespec pause = {0, 10000000};
        nanosleep(&pause, NULL);
    }
    if (got == in->pid && WIFSIGNALED(status))
        snprintf(text, size, "killed by signal %d (%s)", WTERMSIG(status),
                 strsignal(WTERMSIG(status)));
    else if (got == in->pid && WIFEXITED(status))
        snprintf(text, size, "exit status %d", WEXITSTATUS(status));
    else
        snprintf(text, size, "no reply");
    if (got == in->pid) in->pid = 0;
}

static void runtime_ended(Instance *in, const char *function) {
    char how[128];
    if (in->fd >= 0) close(in->fd);
    in->fd = -1;
    describe_end(in, how, sizeof how);
    in->fatal = 1;
    say(&in->cb, in->name, fmi2Fatal, "%s: the FMU's runtime process ended (%s); the instance "
        "is lost, only fmi2FreeInstance is possible", function, how);
}

/* send the request built since begin(), read the reply into buf; the reply's status, or
   fmi2Fatal if the runtime is gone. Log messages go to the host; in->at is at the payload. */
static fmi2Status call(Instance *in, const char *function) {
    if (in->fatal) return fmi2Fatal;
    uint32_t length = (uint32_t)(in->len - 4);
    memcpy(in->buf, &length, 4);
    unsigned char head[4];
    if (write_all(in->fd, in->buf, in->len) || read_all(in->fd, head, 4)) {
        runtime_ended(in, function);
        return fmi2Fatal;
    }
    memcpy(&length, head, 4);
    in->len = 0;
    if (reserve(in, length) || read_all(in->fd, in->buf, length)) {
        runtime_ended(in, function);
        return fmi2Fatal;
    }
    in->len = length;
    in->at = 0;
    in->served = 0;
    int32_t status = (int32_t)take_u32(in);
    in->state = (int)take_u32(in);
    in->time = take_f64(in);
    uint32_t n = take_u32(in);
    for (uint32_t i = 0; i < n; i++) {
        int32_t s = (int32_t)take_u32(in);
        char *category = take_str(in), *message = take_str(in);
        if (category && message && s >= fmi2OK && s <= fmi2Pending)
            log_text(&in->cb, in->name, (fmi2Status)s, category, message);
        free(category);
        free(message);
    }
    if (status < fmi2OK || status > fmi2Pending) status = fmi2Fatal;
    if (status == fmi2Fatal) in->fatal = 1;
    return (fmi2Status)status;
}

/* -- the shared memory --------------------------------------------------------------------- */

static int map_memory(Instance *in, int memfd) {
    bridge_layout layout;
    if (pread(memfd, &layout, sizeof layout, 0) != (ssize_t)sizeof layout ||
        layout.protocol != BRIDGE_PROTOCOL)
        return -1;
    void *memory = mmap(NULL, layout.size, PROT_READ | PROT_WRITE, MAP_SHARED, memfd, 0);
    if (memory == MAP_FAILED) return -1;
    in->memory = memory;
    in->memory_size = layout.size;
    in->layout = layout;
#define AT(type, offset) ((type *)(in->memory + layout.offset))
    in->reals = AT(double, reals_offset);
    in->valid = AT(unsigned char, valid_offset);
    in->engine = (bridge_engine *)(in->memory + BRIDGE_ENGINE_OFFSET);
    in->output_vrs = AT(uint32_t, outputs_vr_offset);
    in->held_vrs = AT(uint32_t, held_vr_offset);
    in->x = AT(double, x_offset);
    in->previous = AT(double, previous_offset);
    in->held = AT(double, held_offset);
    in->phi = AT(double, phi_offset);
    in->g_prev = AT(double, g_prev_offset);
    in->g_next = AT(double, g_next_offset);
    in->g_held = AT(double, g_held_offset);
    in->c = AT(double, c_offset);
    in->d_next = AT(double, d_next_offset);
    in->d_held = AT(double, d_held_offset);
    in->ends = AT(double, ends_offset);
    in->signals = AT(double, signals_offset);
#undef AT
    /* the engine by columns, each padded to whole lanes: at most every input of a product */
    size_t columns = (size_t)layout.max_states + 2 * layout.max_signals + layout.max_held + 1;
    size_t x_lanes = (layout.max_states + LANES - 1) / LANES + 1,
           y_lanes = (layout.n_outputs + LANES - 1) / LANES + 1;
    if (posix_memalign((void **)&in->a_x, sizeof(lanes), columns * x_lanes * sizeof(lanes)) ||
        posix_memalign((void **)&in->a_y, sizeof(lanes), columns * y_lanes * sizeof(lanes)) ||
        posix_memalign((void **)&in->x_next, sizeof(lanes), x_lanes * sizeof(lanes)) ||
        posix_memalign((void **)&in->y_next, sizeof(lanes), y_lanes * sizeof(lanes)))
        return -1;
    in->w = calloc(columns, sizeof(double));
    size_t n = layout.n_reals ? layout.n_reals : 1;
    in->is_input = calloc(n, 1);
    in->known = calloc(n, 1);
    in->last_input = calloc(n, sizeof(double));
    in->set_vrs = calloc(n, sizeof(uint32_t));
    in->set_values = calloc(n, sizeof(double));
    if (!in->w || !in->is_input || !in->known || !in->last_input || !in->set_vrs ||
        !in->set_values)
        return -1;
    const uint32_t *inputs = (const uint32_t *)(in->memory + layout.inputs_vr_offset);
    for (uint32_t i = 0; i < layout.n_inputs; i++)
        if (inputs[i] < layout.n_reals) in->is_input[inputs[i]] = 1;
    return 0;
}

/* fmi2SetReal of inputs in step mode, which the bridge cannot refuse: kept here and sent with
   the next request, and given to the engine's held inputs at once; a value equal to the one
   last set changes nothing. 1 if taken. */
static int take_inputs(Instance *in, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    if (!in->is_input || in->state != STATE_STEPPING) return 0;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= in->layout.n_reals || !in->is_input[vr[i]]) return 0;
    const bridge_engine *e = in->engine;
    for (size_t i = 0; i < n; i++) {
        uint32_t r = vr[i];
        for (uint32_t k = 0; e && e->active && k < e->p; k++)
            if (in->held_vrs[k] == r) in->held[k] = value[i];
        if (in->known[r] && memcmp(&in->last_input[r], &value[i], sizeof(double)) == 0) continue;
        uint32_t k = 0; /* a value set twice before a request: the last one */
        while (k < in->n_set && in->set_vrs[k] != r) k++;
        if (k == in->n_set) in->n_set++;
        in->set_vrs[k] = r;
        in->set_values[k] = value[i];
        in->last_input[r] = value[i];
        in->known[r] = 1;
    }
    return 1;
}

/* the inputs may have changed behind the host's back (a restored state, a reset) */
static void forget_inputs(Instance *in) {
    if (in->known) memset(in->known, 0, in->layout.n_reals ? in->layout.n_reals : 1);
}

/* fabs as the compiler's built-in (isfinite is one in math.h): the library needs no libm */
#define fabs __builtin_fabs

/* The matrices of an engine side by side, [Phi G_prev G_next G_held] (rows: the states) and
   [C D_next D_held] (rows: the outputs), rearranged for product(): the rows padded with zeros
   to whole lanes and cut into panels of PANEL lanes at most; each panel stored by columns, so
   that a product is one multiply-add of whole lanes per column, and every row's sum keeps the
   order of its columns. */
static void engine_prepare(Instance *in) {
    const bridge_engine *e = in->engine;
    const uint32_t n = e->n, m = e->m, p = e->p, q = in->layout.n_outputs;
    const struct {
        lanes *into;
        uint32_t rows, count;
        const double *blocks[4];
        uint32_t widths[4];
    } products[2] = {{in->a_x, n, 4, {in->phi, in->g_prev, in->g_next, in->g_held}, {n, m, m, p}},
                     {in->a_y, q, 3, {in->c, in->d_next, in->d_held}, {n, m, p}}};
    for (int i = 0; i < 2; i++) {
        const uint32_t rows = products[i].rows, all = (rows + LANES - 1) / LANES;
        double *at = (double *)products[i].into;
        for (uint32_t first = 0; first < all; first += PANEL) {
            const uint32_t panel = all - first < PANEL ? all - first : PANEL;
            for (uint32_t b = 0; b < products[i].count; b++) {
                const double *block = products[i].blocks[b];
                const uint32_t width = products[i].widths[b];
                for (uint32_t k = 0; k < width; k++)
                    for (uint32_t r = first * LANES; r < (first + panel) * LANES; r++)
                        *at++ = r < rows ? block[(size_t)r * width + k] : 0.0;
            }
        }
    }
    in->prepared = e->generation;
}

/* out = A w for one panel of N lanes of A (engine_prepare), its sums in registers */
#define PANEL_PRODUCT(N)                                                                     \
    static void panel_##N(lanes *out, const lanes *a, const double *w, uint32_t columns) {   \
        lanes sum[N];                                                                        \
        _Pragma("GCC unroll 8") for (int r = 0; r < N; r++) sum[r] = (lanes){0.0, 0.0};     \
        for (uint32_t j = 0; j < columns; j++, a += N) {                                     \
            const lanes wj = {w[j], w[j]};                                                   \
            _Pragma("GCC unroll 8") for (int r = 0; r < N; r++) sum[r] += a[r] * wj;         \
        }                                                                                    \
        _Pragma("GCC unroll 8") for (int r = 0; r < N; r++) out[r] = sum[r];                \
    }
PANEL_PRODUCT(1) PANEL_PRODUCT(2) PANEL_PRODUCT(3) PANEL_PRODUCT(4) PANEL_PRODUCT(5)
PANEL_PRODUCT(6)

/* out = A w for A as engine_prepare stores it, `columns` columns of `count` lanes */
static void product(lanes *out, const lanes *a, const double *w, uint32_t columns,
                    uint32_t count) {
    static void (*const panels[PANEL + 1])(lanes *, const lanes *, const double *, uint32_t) = {
        NULL, panel_1, panel_2, panel_3, panel_4, panel_5, panel_6};
    for (uint32_t first = 0; first < count; first += PANEL) {
        const uint32_t panel = count - first < PANEL ? count - first : PANEL;
        panels[panel](out + first, a, w, columns);
        a += (size_t)columns * panel;
    }
}

/* The next step in the host, if the engine can take it: the bridge's checks of do_step (step
   mode, a positive finite step, the time where the last step ended), the engine's step size,
   and for an internal track the next row of the block, met at its end time as the simulator
   meets it; then x <- Phi x + G_prev s_prev + G_next s_next + G_held u, y = C x + D_next s_next
   + D_held u. A non-finite output is left to the runtime, which takes the step and says so.
   1 if taken. */
static int engine_step(Instance *in, double t, double h) {
    bridge_engine *e = in->engine;
    if (!e || !e->active || in->state != STATE_STEPPING) return 0;
    double now = in->time, scale = fabs(now) > h ? fabs(now) : h;
    if (!(h > 0.0 && h < INFINITY) || !(t == now || fabs(t - now) <= 1e-9 * scale) ||
        h != e->step_size)
        return 0;
    const uint32_t n = e->n, m = e->m, p = e->p, q = in->layout.n_outputs, i = e->served;
    const double end = t + h, *next = NULL;
    if (m) {
        double tolerance = 1e-9 * (fabs(end) > 1.0 ? fabs(end) : 1.0);
        if (i >= e->count || !(fabs(in->ends[i] - end) <= tolerance)) return 0;
        next = in->signals + (size_t)i * m;
    }
    if (in->prepared != e->generation) engine_prepare(in);
    double *w = in->w;
    const double *x = (const double *)in->x_next, *y = (const double *)in->y_next;
    memcpy(w, in->x, n * sizeof *w);
    memcpy(w + n, in->previous, m * sizeof *w);
    if (m) memcpy(w + n + m, next, m * sizeof *w);
    memcpy(w + n + 2 * m, in->held, p * sizeof *w);
    product(in->x_next, in->a_x, w, n + 2 * m + p, (n + LANES - 1) / LANES);
    memcpy(w, x, n * sizeof *w);
    if (m) memcpy(w + n, next, m * sizeof *w);
    memcpy(w + n + m, in->held, p * sizeof *w);
    product(in->y_next, in->a_y, w, n + m + p, (q + LANES - 1) / LANES);
    for (uint32_t o = 0; o < q; o++)
        if (!isfinite(y[o])) return 0;
    memcpy(in->x, x, n * sizeof *x);
    if (m) memcpy(in->previous, next, m * sizeof *next);
    for (uint32_t o = 0; o < q; o++) in->reals[in->output_vrs[o]] = y[o];
    e->served++;
    e->time = end;
    in->served++;
    in->time = end;
    return 1;
}

/* -- the runtime process ------------------------------------------------------------------- */

static int memfd(const char *name) {
#ifdef SYS_memfd_create
    return (int)syscall(SYS_memfd_create, name, 1u /* MFD_CLOEXEC */);
#else
    (void)name;
    errno = ENOSYS;
    return -1;
#endif
}

/* argv and environment of the runtime, then posix_spawn; 0 or errno */
static int spawn_runtime(Instance *in, const char *runtime, const bridge_config *c,
                         const char *resources, int socket_fd, int memory_fd) {
    const char *argv[8 + 2 * BRIDGE_MAX_PATHS];
    int a = 0;
    argv[a++] = runtime;
    argv[a++] = c->python_library;
    argv[a++] = c->python_home;
    argv[a++] = c->bridge_module;
    argv[a++] = resources; /* the bridge, the slave and the model are there */
    for (int i = 0; i < c->n_python_path; i++) argv[a++] = c->python_path[i];
    argv[a] = NULL;
    /* nothing of the host's environment but the BLAS kernel's choice (some processors need
       it), a library path for the FMU's own libraries, and one BLAS thread */
    static const char *passed[] = {"OPENBLAS_CORETYPE=", "OPENBLAS_L2_SIZE="};
    char *envp[8], *library_path = NULL;
    int e = 0;
    for (char **v = environ; v && *v; v++)
        for (size_t k = 0; k < sizeof passed / sizeof *passed; k++)
            if (!strncmp(*v, passed[k], strlen(passed[k])) && e < 4) envp[e++] = *v;
    if (c->library_path[0] && asprintf(&library_path, "LD_LIBRARY_PATH=%s", c->library_path) > 0)
        envp[e++] = library_path;
    envp[e++] = "OPENBLAS_NUM_THREADS=1";
    envp[e] = NULL;

    /* above the runtime's numbers, so that the first dup2 cannot overwrite the second */
    int high_socket = fcntl(socket_fd, F_DUPFD_CLOEXEC, 16);
    int high_memory = fcntl(memory_fd, F_DUPFD_CLOEXEC, 16);
    if (high_socket < 0 || high_memory < 0) {
        int error = errno;
        if (high_socket >= 0) close(high_socket);
        free(library_path);
        return error;
    }
    posix_spawn_file_actions_t files;
    posix_spawnattr_t attr;
    posix_spawn_file_actions_init(&files);
    posix_spawn_file_actions_adddup2(&files, high_socket, BRIDGE_SOCKET_FD);
    posix_spawn_file_actions_adddup2(&files, high_memory, BRIDGE_MEMORY_FD);
    posix_spawn_file_actions_addopen(&files, 0, "/dev/null", O_RDONLY, 0);
    posix_spawnattr_init(&attr);
    sigset_t none, all;
    sigemptyset(&none);
    sigfillset(&all);
    posix_spawnattr_setsigmask(&attr, &none);
    posix_spawnattr_setsigdefault(&attr, &all);
    /* a group of its own: a Ctrl-C at the host's terminal is the host's to handle */
    posix_spawnattr_setpgroup(&attr, 0);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF |
                                        POSIX_SPAWN_SETPGROUP);
    int error = posix_spawn(&in->pid, runtime, &files, &attr, (char *const *)argv, envp);
    if (error == EACCES && chmod(runtime, 0755) == 0) /* a host that dropped the mode bits */
        error = posix_spawn(&in->pid, runtime, &files, &attr, (char *const *)argv, envp);
    posix_spawn_file_actions_destroy(&files);
    posix_spawnattr_destroy(&attr);
    close(high_socket);
    close(high_memory);
    free(library_path);
    return error;
}

static void free_instance(Instance *in) {
    if (!in) return;
    if (in->fd >= 0) close(in->fd); /* the runtime reads the end of the socket and exits */
    if (in->pid > 0) {
        int status;
        pid_t got = 0;
        for (int i = 0; i < 300 && (got = waitpid(in->pid, &status, WNOHANG)) == 0; i++) {
            struct timespec pause = {0, 10000000};
            nanosleep(&pause, NULL);
        }
        if (got == 0) {
            kill(in->pid, SIGKILL);
            waitpid(in->pid, &status, 0);
        }
    }
    if (in->memory) munmap(in->memory, in->memory_size);
    free(in->is_input), free(in->known), free(in->last_input), free(in->set_vrs);
    free(in->set_values);
    free(in->a_x), free(in->a_y), free(in->x_next), free(in->y_next), free(in->w);
    for (size_t i = 0; i < in->n_strings; i++) free(in->strings[i]);
    free(in->strings);
    free(in->buf);
    free(in->name);
    free(in);
}

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions || !functions->logger) return NULL; /* FMI 2.0: both are required */
    if (fmuType != fmi2CoSimulation) {
        say(functions, instanceName, fmi2Error,
            "fmi2Instantiate: this FMU supports co-simulation only (fmuType = fmi2CoSimulation)");
        return NULL;
    }
    char binary[4096];
    if (own_path(binary, sizeof binary)) {
        say(functions, instanceName, fmi2Error, "fmi2Instantiate: cannot find the FMU's own "
            "binary in /proc/self/maps");
        return NULL;
    }
    char *resources = uri_to_path(fmuResourceLocation);
    if (!resources) { /* a host that passes no usable URI: the resources next to binaries/ */
        char path[4096];
        snprintf(path, sizeof path, "%s", binary);
        for (int up = 0; up < 3; up++) {
            char *slash = strrchr(path, '/');
            if (slash) *slash = '\0';
        }
        strncat(path, "/resources", sizeof path - strlen(path) - 1);
        resources = strdup(path);
    }
    char error[8192];
    bridge_config config;
    if (!resources || read_config(resources, &config, error, sizeof error)) {
        say(functions, instanceName, fmi2Error, "fmi2Instantiate: %s",
            resources ? error : "out of memory");
        free(resources);
        return NULL;
    }
    int major = 0, minor = 0, need_major = 0, need_minor = 0;
    if (config.glibc && sscanf(config.glibc, "%d.%d", &need_major, &need_minor) == 2 &&
        sscanf(gnu_get_libc_version(), "%d.%d", &major, &minor) == 2 &&
        (major < need_major || (major == need_major && minor < need_minor))) {
        say(functions, instanceName, fmi2Error, "fmi2Instantiate: this machine's C library is "
            "glibc %s; the FMU's runtime needs glibc %s or newer (run it on a newer Linux, or "
            "build the FMU on this one)", gnu_get_libc_version(), config.glibc);
        free_config(&config);
        free(resources);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, config.guid) != 0) {
        say(functions, instanceName, fmi2Error,
            "fmi2Instantiate: GUID %s does not match this FMU's %s (modelDescription.xml)",
            fmuGUID ? fmuGUID : "(null)", config.guid);
        free_config(&config);
        free(resources);
        return NULL;
    }
    Instance *in = calloc(1, sizeof *in);
    if (!in) {
        free_config(&config);
        free(resources);
        return NULL;
    }
    in->name = strdup(instanceName ? instanceName : "");
    in->cb = *functions;
    in->fd = -1;
    /* <model>.so -> <model>_runtime */
    char runtime[4096];
    snprintf(runtime, sizeof runtime, "%s", binary);
    char *dot = strrchr(runtime, '.');
    if (dot && dot > strrchr(runtime, '/')) *dot = '\0';
    strncat(runtime, "_runtime", sizeof runtime - strlen(runtime) - 1);

    int pair[2] = {-1, -1}, shared = memfd("railride-bridge");
    int failed = shared < 0 || socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, pair) != 0;
    int spawn_error = failed ? 0 : spawn_runtime(in, runtime, &config, resources, pair[1], shared);
    if (pair[1] >= 0) close(pair[1]);
    in->fd = pair[0];
    if (failed || spawn_error) {
        if (failed)
            say(functions, instanceName, fmi2Error, "fmi2Instantiate: cannot make the FMU's "
                "channel to its runtime: %s", strerror(errno));
        else
            say(functions, instanceName, fmi2Error, "fmi2Instantiate: cannot start the FMU's "
                "runtime %s: %s%s", runtime, strerror(spawn_error),
                spawn_error == EACCES ? " (is the folder the FMU was extracted to mounted "
                "noexec? extract it where programs may run)" : "");
        in->pid = 0;
        if (shared >= 0) close(shared);
        free_config(&config);
        free(resources);
        free_instance(in);
        return NULL;
    }
    char interpreter[256];
    snprintf(interpreter, sizeof interpreter, "%s Python, in the FMU's runtime process %d",
             strcmp(config.runtime, "bundled") == 0 ? "the FMU's own" : "the building machine's",
             (int)in->pid);
    begin(in, OP_INSTANTIATE);
    put_str(in, config.slave_module);
    put_str(in, config.slave_class);
    put_str(in, in->name);
    put_str(in, resources);
    put_str(in, interpreter);
    put_i32(in, visible ? 1 : 0);
    put_i32(in, loggingOn ? 1 : 0);
    free_config(&config);
    free(resources);
    fmi2Status status = call(in, "fmi2Instantiate");
    if (status == fmi2Fatal) { /* the runtime ended before it could say why: already said */
        close(shared);
        free_instance(in);
        return NULL;
    }
    if (status > fmi2Warning || map_memory(in, shared)) {
        if (status <= fmi2Warning)
            say(functions, instanceName, fmi2Error, "fmi2Instantiate: the FMU's runtime speaks "
                "another protocol than its binary (a damaged FMU: extract it again)");
        close(shared);
        free_instance(in);
        return NULL;
    }
    close(shared);
    return in;
}

/* -- every other function ---------------------------------------------------------------- */

#define INSTANCE(c)                              \
    Instance *in = (Instance *)(c);              \
    if (!in) return fmi2Error;                   \
    if (in->fatal) return fmi2Fatal;

FMI2_Export void fmi2FreeInstance(fmi2Component c) { free_instance((Instance *)c); }

static fmi2Status simple(fmi2Component c, enum bridge_op op, const char *function) {
    INSTANCE(c);
    begin(in, op);
    fmi2Status status = call(in, function);
    if (op == OP_RESET) forget_inputs(in);
    return status;
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                                           const fmi2String categories[]) {
    INSTANCE(c);
    if (n && !categories) return fmi2Error;
    begin(in, OP_SET_DEBUG_LOGGING);
    put_i32(in, on ? 1 : 0);
    put_u32(in, (uint32_t)n);
    for (size_t i = 0; i < n; i++) put_str(in, categories[i]);
    return call(in, "fmi2SetDebugLogging");
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                                           fmi2Real start, fmi2Boolean stopDef, fmi2Real stop) {
    INSTANCE(c);
    begin(in, OP_SETUP_EXPERIMENT);
    put_i32(in, tolDef ? 1 : 0);
    put_f64(in, tol);
    put_f64(in, start);
    put_i32(in, stopDef ? 1 : 0);
    put_f64(in, stop);
    return call(in, "fmi2SetupExperiment");
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return simple(c, OP_ENTER_INITIALIZATION_MODE, "fmi2EnterInitializationMode");
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return simple(c, OP_EXIT_INITIALIZATION_MODE, "fmi2ExitInitializationMode");
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) {
    return simple(c, OP_TERMINATE, "fmi2Terminate");
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c) { return simple(c, OP_RESET, "fmi2Reset"); }

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    INSTANCE(c);
    if (engine_step(in, t, h)) return fmi2OK;
    /* a new block of track, another step size, the first step: a new engine, if the bridge
       would take the step (else the runtime refuses it with its message) */
    double now = in->time, scale = fabs(now) > h ? fabs(now) : h;
    if (in->layout.capacity && in->state == STATE_STEPPING && h > 0.0 && h < INFINITY &&
        (t == now || fabs(t - now) <= 1e-9 * scale)) {
        begin(in, OP_ENGINE);
        put_f64(in, t);
        put_f64(in, h);
        fmi2Status status = call(in, "fmi2DoStep");
        if (status == fmi2OK && engine_step(in, t, h)) return fmi2OK;
        if (status > fmi2Discard) return status;
    }
    begin(in, OP_DO_STEP);
    put_f64(in, t);
    put_f64(in, h);
    put_i32(in, noSetFMUStatePriorToCurrentPoint ? 1 : 0);
    return call(in, "fmi2DoStep");
}

/* the values of a get, from the reply's payload */
static fmi2Status get_values(Instance *in, enum bridge_op op, const char *function,
                             const fmi2ValueReference vr[], size_t n, void *value, size_t size) {
    begin(in, op);
    put_u32(in, (uint32_t)n);
    put(in, vr, n * sizeof *vr);
    fmi2Status status = call(in, function);
    if (status <= fmi2Warning) {
        const void *p = take(in, n * size);
        if (p) memcpy(value, p, n * size);
        else status = fmi2Error;
    }
    return status;
}

static fmi2Status set_values(Instance *in, enum bridge_op op, const char *function,
                             const fmi2ValueReference vr[], size_t n, const void *value,
                             size_t size) {
    begin(in, op);
    put_u32(in, (uint32_t)n);
    put(in, vr, n * sizeof *vr);
    put(in, value, n * size);
    fmi2Status status = call(in, function);
    forget_inputs(in);
    return status;
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                   fmi2Real value[]) {
    INSTANCE(c);
    if (n && (!vr || !value)) return fmi2Error;
    /* the mirrored values need no call */
    size_t i, count = in->layout.n_reals;
    for (i = 0; i < n && vr[i] < count && in->valid[vr[i]]; i++) value[i] = in->reals[vr[i]];
    if (i == n) return fmi2OK;
    return get_values(in, OP_GET_REAL, "fmi2GetReal", vr, n, value, sizeof(fmi2Real));
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      fmi2Integer value[]) {
    INSTANCE(c);
    if (n && (!vr || !value)) return fmi2Error;
    return get_values(in, OP_GET_INTEGER, "fmi2GetInteger", vr, n, value, sizeof(fmi2Integer));
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      fmi2Boolean value[]) {
    INSTANCE(c);
    if (n && (!vr || !value)) return fmi2Error;
    return get_values(in, OP_GET_BOOLEAN, "fmi2GetBoolean", vr, n, value, sizeof(fmi2Boolean));
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     fmi2String value[]) {
    INSTANCE(c);
    if (n && (!vr || !value)) return fmi2Error;
    begin(in, OP_GET_STRING);
    put_u32(in, (uint32_t)n);
    put(in, vr, n * sizeof *vr);
    fmi2Status status = call(in, "fmi2GetString");
    if (status > fmi2Warning) return status;
    /* the strings stay valid until the next call */
    for (size_t i = 0; i < in->n_strings; i++) free(in->strings[i]);
    free(in->strings);
    in->strings = calloc(n ? n : 1, sizeof *in->strings);
    in->n_strings = in->strings ? n : 0;
    for (size_t i = 0; i < in->n_strings; i++) {
        in->strings[i] = take_str(in);
        value[i] = in->strings[i];
        if (!value[i]) {
            say(&in->cb, in->name, fmi2Error, "fmi2GetString: the slave returned no string %zu", i);
            return fmi2Error;
        }
    }
    return status;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                   const fmi2Real value[]) {
    INSTANCE(c);
    if (n && (!vr || !value)) {
        say(&in->cb, in->name, fmi2Error, "fmi2SetReal: NULL array for %zu values", n);
        return fmi2Error;
    }
    if (take_inputs(in, vr, n, value)) return fmi2OK;
    return set_values(in, OP_SET_REAL, "fmi2SetReal", vr, n, value, sizeof(fmi2Real));
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Integer value[]) {
    INSTANCE(c);
    if (n && (!vr || !value)) {
        say(&in->cb, in->name, fmi2Error, "fmi2SetInteger: NULL array for %zu values", n);
        return fmi2Error;
    }
    return set_values(in, OP_SET_INTEGER, "fmi2SetInteger", vr, n, value, sizeof(fmi2Integer));
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Boolean value[]) {
    INSTANCE(c);
    if (n && (!vr || !value)) {
        say(&in->cb, in->name, fmi2Error, "fmi2SetBoolean: NULL array for %zu values", n);
        return fmi2Error;
    }
    return set_values(in, OP_SET_BOOLEAN, "fmi2SetBoolean", vr, n, value, sizeof(fmi2Boolean));
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     const fmi2String value[]) {
    INSTANCE(c);
    if (n && (!vr || !value)) return fmi2Error;
    for (size_t i = 0; i < n; i++)
        if (!value[i]) {
            say(&in->cb, in->name, fmi2Error, "fmi2SetString: value %zu is NULL", i);
            return fmi2Error;
        }
    begin(in, OP_SET_STRING);
    put_u32(in, (uint32_t)n);
    put(in, vr, n * sizeof *vr);
    for (size_t i = 0; i < n; i++) put_str(in, value[i]);
    return call(in, "fmi2SetString");
}

/* -- FMU state: a number the runtime knows the state by ------------------------------------ */

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    INSTANCE(c);
    if (!state) return fmi2Error;
    begin(in, OP_GET_STATE);
    put_u32(in, (uint32_t)(uintptr_t)*state); /* FMI: a given state is overwritten */
    fmi2Status status = call(in, "fmi2GetFMUstate");
    if (status <= fmi2Warning) *state = (fmi2FMUstate)(uintptr_t)take_u32(in);
    return status;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    INSTANCE(c);
    if (!state) {
        say(&in->cb, in->name, fmi2Error, "fmi2SetFMUstate: NULL state");
        return fmi2Error;
    }
    begin(in, OP_SET_STATE);
    put_u32(in, (uint32_t)(uintptr_t)state);
    fmi2Status status = call(in, "fmi2SetFMUstate");
    forget_inputs(in);
    return status;
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    INSTANCE(c);
    if (!state || !*state) return fmi2OK;
    begin(in, OP_FREE_STATE);
    put_u32(in, (uint32_t)(uintptr_t)*state);
    *state = NULL;
    return call(in, "fmi2FreeFMUstate");
}

static fmi2Status unsupported(fmi2Component c, const char *function, const char *why) {
    INSTANCE(c);
    say(&in->cb, in->name, fmi2Error, "%s is not supported (%s)", function, why);
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s, (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize", "canSerializeFMUstate = false");
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[],
                                             size_t n) {
    (void)s, (void)b, (void)n;
    return unsupported(c, "fmi2SerializeFMUstate", "canSerializeFMUstate = false");
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                               fmi2FMUstate *s) {
    (void)s, (void)b, (void)n;
    return unsupported(c, "fmi2DeSerializeFMUstate", "canSerializeFMUstate = false");
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                                    size_t nu, const fmi2ValueReference z[],
                                                    size_t nz, const fmi2Real dz[],
                                                    fmi2Real du[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)dz, (void)du;
    return unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative = false");
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                   size_t n, const fmi2Integer order[],
                                                   const fmi2Real v[]) {
    (void)vr, (void)n, (void)order, (void)v;
    return unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs = false");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                    size_t n, const fmi2Integer order[],
                                                    fmi2Real v[]) {
    (void)vr, (void)n, (void)order, (void)v;
    return unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) {
    return unsupported(c, "fmi2CancelStep", "fmi2DoStep never returns fmi2Pending");
}

/* -- status queries -------------------------------------------------------------------------- */

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    INSTANCE(c);
    (void)k, (void)v;
    return fmi2Discard; /* no asynchronous steps: nothing pending */
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    INSTANCE(c);
    if (!v) return fmi2Error;
    begin(in, OP_REAL_STATUS);
    put_i32(in, (int32_t)k);
    fmi2Status status = call(in, "fmi2GetRealStatus");
    double value = take_f64(in);
    if (status == fmi2OK) *v = value;
    return status;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k,
                                            fmi2Integer *v) {
    INSTANCE(c);
    (void)k, (void)v;
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k,
                                            fmi2Boolean *v) {
    INSTANCE(c);
    if (!v) return fmi2Error;
    begin(in, OP_BOOLEAN_STATUS);
    put_i32(in, (int32_t)k);
    fmi2Status status = call(in, "fmi2GetBooleanStatus");
    uint32_t value = take_u32(in);
    if (status == fmi2OK) *v = value ? fmi2True : fmi2False;
    return status;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k,
                                           fmi2String *v) {
    INSTANCE(c);
    (void)k, (void)v;
    return fmi2Discard;
}
