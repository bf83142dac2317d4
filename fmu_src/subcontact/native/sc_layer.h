/*
 * What the FMI 2.0 and FMI 3.0 layers of the standalone FMUs share (fmi2.c, fmi3.c; sc_layer.c): the model
 * helpers of sc_model.h (sc_vr, sc_fail, sc_log through the layer's own logger), message formatting of any
 * length, log categories, the "allowed in" list of a wrong-state message, the checks of the variable table
 * (parameters finite and within min/max, inputs finite), the communication-point grid, and the FMU state as
 * a block of bytes (a header with magic, format, a hash of the GUID / instantiation token, sizes and a
 * checksum; the values and the model's plain data follow).
 */
#ifndef SC_LAYER_H
#define SC_LAYER_H

#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include "sc_model.h"

/* ---- logging ------------------------------------------------------------------------------------ */
/* the log categories both layers declare: one per status (OK ... Fatal), then the layer's extra ones */
#define SC_NSTATUS_CATEGORIES 5
extern const char *const SC_STATUS_CATEGORY[SC_NSTATUS_CATEGORIES];

typedef struct {
    int on;                  /* loggingOn */
    int all;                 /* every category (none named, or "logAll") */
    unsigned int mask;       /* bit i: category i of the layer's list */
} sc_log_filter;

/* whether a message of this status (category index cat, or -1: by status) passes the filter; errors and
 * worse always pass while logging is on */
int sc_log_wants(const sc_log_filter *f, int status, int cat);

/* set the filter from fmiXSetDebugLogging's arguments against the category names `names` (n_names of them;
 * "logAll" is accepted too); returns -1, or the index in `categories` of the first unknown name (the names
 * before it are then in effect) */
int sc_log_set(sc_log_filter *f, int logging_on, size_t n, const char *const categories[], const char *const names[],
               size_t n_names);

/* vsnprintf into `small` (size n); when longer, into a malloc'ed buffer returned (free it) or NULL when out
 * of memory (then `small` holds the cut message). *text is the formatted message either way. */
char *sc_vformat(char *small, size_t n, const char **text, const char *fmt, va_list ap);

/* the names of the states in `allowed` (bit i: names[i]), comma separated, into buf */
void sc_state_list(char *buf, size_t size, unsigned int allowed, const char *const names[], int n_names);

/* implemented by the layer (fmi2.c / fmi3.c): a line from a model function to the instance's logger */
void sc_layer_log(void *instance, int status, const char *line);

/* ---- the variable table ---------------------------------------------------------------------- */
void sc_start_values(double *vals);
/* 1 if every parameter is finite and within the table's min/max; else 0 and a message in ctx->msg */
int sc_check_parameters(sc_ctx *ctx);
/* the first input (table index) that is not finite, or -1 */
int sc_bad_input(const double *vals);
/* t + h, snapped to t0 + n h when it is that up to rounding (fmu_glue/slave.py, _grid_time) */
double sc_grid_time(double t0, double t, double h);

/* ---- FMU state -------------------------------------------------------------------------------- */
/* the layer's flags saved with a state (fmi_state: the layer's state bit; extra: layer-specific bits) */
typedef struct {
    uint32_t fmi_state, extra;
    int32_t dirty, configured, failed, changes;
    double time, start_time;
} sc_state_flags;

/* bytes of a state of this model */
size_t sc_state_size(void);
/* the state of ctx (values, data) and flags into bytes (sc_state_size() of them); `format` tells the
 * layers apart (an FMI 2 state is no FMI 3 state) */
void sc_state_capture(const sc_ctx *ctx, const sc_state_flags *flags, uint32_t format, unsigned char *bytes);
/* why bytes are not a state of this FMU for this layer (NULL: they are); valid_states: the mask of the
 * layer's state bits */
const char *sc_state_problem(const unsigned char *bytes, size_t size, uint32_t format, uint32_t valid_states);
/* the flags of a state's bytes, and a pointer to its model data (for the model's check_state) */
void sc_state_peek(const unsigned char *bytes, sc_state_flags *flags, const void **data);
/* bytes (already checked) into ctx and flags */
void sc_state_restore(sc_ctx *ctx, sc_state_flags *flags, const unsigned char *bytes);

/* ---- the FMU-state store: an instance's states (both layers' fmiXGet/Set/Free/Serialize/DeserializeFMUstate;
 * the layer logs, naming its call, what these functions return) --------------------------------------------- */
typedef struct sc_state_node {
    struct sc_state_node *next;
    uint32_t magic;
    unsigned char *bytes;        /* sc_state_size() bytes: header, values, data */
} sc_state_node;

typedef struct {
    sc_state_node *head;
    void *(*alloc)(size_t, size_t);   /* calloc-like (FMI 2.0: the host's allocateMemory) */
    void (*free_)(void *);
} sc_state_store;

#define SC_STORE_OK 0
#define SC_STORE_UNKNOWN 1       /* not a state of this instance (never taken, or freed) */
#define SC_STORE_NO_MEMORY 2
#define SC_STORE_REFUSED 3       /* the message is in `why` */

/* the store's state `s` is, or NULL */
sc_state_node *sc_store_find(const sc_state_store *st, const void *s);
/* fmiXGetFMUstate: the state of ctx and flags into *state (an existing state of the store, or a new one when
 * *state is NULL) */
int sc_store_get(sc_state_store *st, void **state, const sc_ctx *ctx, const sc_state_flags *flags, uint32_t format);
/* fmiXSetFMUstate: the state's values and data into ctx (after the model's check_state of a configured
 * state's data: SC_STORE_REFUSED with its message in why), its flags into *flags */
int sc_store_set(const sc_state_store *st, const void *state, sc_ctx *ctx, sc_state_flags *flags, char *why,
                 size_t nwhy);
/* fmiXFreeFMUstate: the state freed, *state NULL (a NULL state: nothing) */
int sc_store_free(sc_state_store *st, void **state);
/* every state freed (fmiXFreeInstance) */
void sc_store_free_all(sc_state_store *st);
/* fmiXSerializeFMUstate: the state's bytes into out (size bytes: at least sc_state_size()) */
int sc_store_serialize(const sc_state_store *st, const void *state, unsigned char *out, size_t size, char *why,
                       size_t nwhy);
/* fmiXDeSerializeFMUstate: checked bytes (sc_state_problem, and clock bits below extra_bits) into *state (an
 * existing state of the store, or a new one when *state is NULL) */
int sc_store_deserialize(sc_state_store *st, void **state, const unsigned char *bytes, size_t size, uint32_t format,
                         uint32_t valid_states, unsigned int extra_bits, char *why, size_t nwhy);

#endif
