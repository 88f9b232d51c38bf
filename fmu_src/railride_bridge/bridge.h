/* What the FMU's two executables share: loader.c (the library a host loads) and runtime.c (the
 * process that runs the model). The Python end of the protocol is server.py; __init__.py of
 * this package documents the whole design.
 */
#ifndef RAILRIDE_BRIDGE_H
#define RAILRIDE_BRIDGE_H

#include <stdint.h>

/* Bumped whenever a message, an operation or the shared-memory layout changes. */
#define BRIDGE_PROTOCOL 2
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

/* The start of the shared memory, written by the runtime at OP_INSTANTIATE. */
typedef struct {
    uint32_t protocol;
    uint32_t n_reals;       /* reals: float64[n_reals] at reals_offset, indexed by value reference */
    uint32_t reals_offset;
    uint32_t valid_offset;  /* valid: uint8[n_reals]; 1 where reals[vr] is fmi2GetReal's answer */
    uint32_t n_outputs;     /* the Real outputs of the steps computed ahead */
    uint32_t capacity;      /* most steps computed ahead */
    uint32_t outputs_vr_offset; /* uint32[n_outputs]: their value references */
    uint32_t ends_offset;   /* float64[capacity]: end time of each step computed ahead [s] */
    uint32_t rows_offset;   /* float64[capacity][n_outputs]: the outputs after each of them */
    uint32_t n_inputs;      /* the Real inputs, which the host may take in step mode itself */
    uint32_t inputs_vr_offset; /* uint32[n_inputs]: their value references */
    uint32_t size;          /* of the whole shared memory [bytes] */
} bridge_layout;

/* The steps computed ahead, after bridge_layout; rewritten by the runtime after each reply. */
typedef struct {
    uint64_t generation;    /* changes with every new block */
    uint32_t count;         /* steps in the block */
    uint32_t served;        /* taken by the runtime itself */
    double step_size;       /* [s] */
    double tolerance;       /* of a step's end time [s] */
    uint32_t finite;        /* every output of the block is finite */
    uint32_t reserved;
} bridge_ahead;

#define BRIDGE_AHEAD_OFFSET 64 /* after bridge_layout */

#endif
