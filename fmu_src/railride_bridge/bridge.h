/* What the FMU's two executables share: loader.c (the library a host loads) and runtime.c (the
 * process that runs the model). The Python end of the protocol is server.py; __init__.py of
 * this package documents the whole design.
 */
#ifndef RAILRIDE_BRIDGE_H
#define RAILRIDE_BRIDGE_H

#include <stdint.h>

/* Bumped whenever a message, an operation or the shared-memory layout changes. */
#define BRIDGE_PROTOCOL 3
#define BRIDGE_MAX_PATHS 64

/* File descriptors of the runtime process: the socket to the host and the shared memory. */
#define BRIDGE_SOCKET_FD 3
#define BRIDGE_MEMORY_FD 4

/* Operations, one per FMI call that reaches the model (request: op, then its payload). */
enum bridge_op {
    OP_INSTANTIATE = 1,
    OP_SET_DEBUG_LOGGING,
    OP_SETUP_EXPERIMENT,
    OP_ENTER_INITIALIZATION_MODE,
    OP_EXIT_INITIALIZATION_MODE,
    OP_TERMINATE,
    OP_RESET,
    OP_DO_STEP,
    OP_GET_REAL,
    OP_GET_INTEGER,
    OP_GET_BOOLEAN,
    OP_GET_STRING,
    OP_SET_REAL,
    OP_SET_INTEGER,
    OP_SET_BOOLEAN,
    OP_SET_STRING,
    OP_GET_STATE,
    OP_SET_STATE,
    OP_FREE_STATE,
    OP_REAL_STATUS,
    OP_BOOLEAN_STATUS,
    OP_ENGINE, /* not an FMI call: the host asks for an engine for steps of h from t on */
};

/* The bridge's FMI state, as a reply reports it. */
enum bridge_state {
    STATE_INSTANTIATED = 0,
    STATE_INITIALISING,
    STATE_STEPPING,
    STATE_TERMINATED,
    STATE_FAILED,
};

/* Every message is a little-endian uint32 length followed by that many bytes.
 *
 * request: uint32 op, uint32 steps served by the host since the last request, float64 the
 *          time they reached [s], uint32 number of input values set since then, each (uint32
 *          value reference, float64 value), then the operation's payload;
 * reply:   int32 status, uint32 bridge state, float64 the bridge's time [s], uint32 number of
 *          log messages, each (int32 status, string category, string message), then the
 *          operation's payload.
 * A string is a uint32 length and UTF-8 bytes.
 */
#define REQUEST_HEAD 20
#define REPLY_HEAD 20

/* The start of the shared memory, written by the runtime at OP_INSTANTIATE: where each array
   is [bytes from the start] and the largest sizes the engine may have. */
typedef struct {
    uint32_t protocol;
    uint32_t n_reals;          /* reals: float64[n_reals], indexed by value reference */
    uint32_t reals_offset;
    uint32_t valid_offset;     /* valid: uint8[n_reals]; 1 where reals[vr] is fmi2GetReal's */
    uint32_t n_inputs;         /* the Real inputs, which the host may take in step mode */
    uint32_t inputs_vr_offset; /* uint32[n_inputs]: their value references */
    uint32_t n_outputs;        /* q: the outputs the engine computes */
    uint32_t outputs_vr_offset; /* uint32[q]: their value references */
    uint32_t max_states, max_signals, max_held, capacity; /* n, m, p and steps at most */
    uint32_t held_vr_offset;   /* uint32[p]: the value references of the held inputs u */
    uint32_t x_offset;         /* float64[n]: the state after the last step */
    uint32_t previous_offset;  /* float64[m]: the track signals at its end */
    uint32_t held_offset;      /* float64[p]: u, the held inputs' current values */
    uint32_t phi_offset, g_prev_offset, g_next_offset, g_held_offset; /* n x (n, m, m, p) */
    uint32_t c_offset, d_next_offset, d_held_offset; /* q x (n, m, p) */
    uint32_t ends_offset;      /* float64[count]: end time of each step of the block [s] */
    uint32_t signals_offset;   /* float64[count][m]: the track signals at each end */
    uint32_t size;             /* of the whole shared memory [bytes] */
} bridge_layout;

/* The engine: what the host needs to take a step itself, written by the runtime after a reply
 * whenever it changes (a new block, a new step size, a new state):
 *   x <- Phi x + G_prev s_prev + G_next s_next + G_held u,   y = C x + D_next s_next + D_held u
 * with s the track signals (m of them, the block's row of each step; none for an external
 * track, whose axle inputs are held inputs) and u the held inputs. Matrices are row-major with
 * their own sizes. The host updates x, the previous signals, u, served and time in place. */
typedef struct {
    uint64_t generation;       /* changes with every engine the runtime writes */
    uint32_t active;           /* 0: every step goes to the runtime */
    uint32_t n, m, p;
    uint32_t count;            /* steps of the block (m > 0; any number when m = 0) */
    uint32_t served;           /* steps the host has taken of it */
    double step_size;          /* [s] */
    double time;               /* of x [s] */
} bridge_engine;

#define BRIDGE_ENGINE_OFFSET 128 /* after bridge_layout */
#define BRIDGE_DATA_OFFSET 256   /* the arrays */

#endif
