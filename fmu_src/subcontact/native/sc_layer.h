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

#endif
