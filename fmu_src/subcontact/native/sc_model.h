/*
 * The interface every standalone model implements (fmi2.c drives it; the FMI 2.0 rules live there only).
 *
 * A model is a variable table (generated from fmu_glue/specs.py by the builder into <Model>_vars.c: names,
 * types, causalities, start values, ranges, in value-reference order) plus three functions on a context:
 * configure (exitInitializationMode: the parameters into the model's own data), compute (the outputs for
 * the current inputs and time) and advance (commit one communication step). Every variable is held as a
 * double in ctx->vals, indexed by value reference (Integer variables hold whole numbers). The model's data
 * is plain data of def->data_size bytes (no pointers into itself, nothing allocated): an FMU state is a copy
 * of it, the values and the clock.
 *
 * The framework checks before calling the model: value references, types, causality (an output cannot be
 * set, a parameter only before exitInitializationMode), the parameters' min/max of the table (and that each
 * is a finite number), every input finite (before compute and advance), the step and the times finite. A model
 * function returns SCM_OK (advance: SCM_OK or SCM_OUTPUTS_WRITTEN), or an error code with a message in
 * ctx->msg (one line, naming the parameter or input; the framework prefixes the instance name).
 */
#ifndef SC_MODEL_H
#define SC_MODEL_H

#include <stddef.h>

#define SC_REAL 'R'
#define SC_INTEGER 'I'
#define SC_INPUT 'i'
#define SC_OUTPUT 'o'
#define SC_PARAMETER 'p'

/* return codes of the model functions */
#define SCM_OK 0
#define SCM_OUTPUTS_WRITTEN 1     /* advance: the outputs at t + h (inputs held) are written */
#define SCM_ERR_PARAMETER (-1)    /* configure: an invalid parameter (message names it) */
#define SCM_ERR_INPUT (-2)        /* an invalid input: the call fails, the instance stays usable */
#define SCM_ERR_DIVERGED (-3)     /* the state left the finite numbers: the instance refuses every later step */
#define SCM_ERR_FAILED (-4)       /* any other failure: the instance refuses every later step */

#define SC_MSG_SIZE 1024

typedef struct {
    const char *name;
    char type;                   /* SC_REAL or SC_INTEGER */
    char causality;              /* SC_INPUT, SC_OUTPUT or SC_PARAMETER */
    unsigned char has_min, has_max;
    double start, min, max;
} sc_var;

typedef struct sc_ctx {
    double *vals;                /* every variable, by value reference */
    void *data;                  /* the model's own data (data_size bytes; zero at instantiation and reset) */
    double time;                 /* the instance's communication point */
    double start_time;
    int outputs_change_on_step;  /* 1: doStep changes the outputs (recomputed after it); 0: a sampled model
                                    whose outputs change only with its inputs (configure may set it) */
    char msg[SC_MSG_SIZE];       /* a failing model function's message */
    void *instance;              /* for sc_log */
} sc_ctx;

/* what a model shell (<Model>.c beside its Python shell) defines: SC_IMPL */
typedef struct {
    size_t data_size;            /* sizeof the model's data */
    int outputs_change_on_step;  /* the default of ctx->outputs_change_on_step */
    /* exitInitializationMode: the parameters (ctx->vals, already checked against the table) into the model's
     * data (zeroed before); SCM_OK, or SCM_ERR_PARAMETER with a message naming the parameter */
    int (*configure)(sc_ctx *ctx);
    /* the outputs for the current inputs (finite), the data and ctx->time into ctx->vals */
    int (*compute)(sc_ctx *ctx);
    /* commit the communication step [t, t + h] (t is ctx->time); SCM_OUTPUTS_WRITTEN when it also wrote the
     * outputs at t + h, SCM_OK when not, or an error code */
    int (*advance)(sc_ctx *ctx, double t, double h);
    /* optional (NULL: none): whether the data of a deserialized FMU state is consistent (indices in range
     * ...); SCM_OK or an error code with a message. Called by fmi2SetFMUstate before the state is used. */
    int (*check_state)(sc_ctx *ctx, const void *data);
} sc_model_impl;

extern const sc_model_impl SC_IMPL;

/* the model of this binary: the generated <Model>_vars.c defines it from the variable table */
typedef struct {
    const char *identifier;      /* modelIdentifier */
    const char *guid;
    unsigned int nvars;
    const sc_var *vars;          /* by value reference */
    const sc_model_impl *impl;
} sc_model_def;

extern const sc_model_def SC_MODEL;

/* status of sc_log (the FMI 2.0 fmi2Status values) */
#define SC_LOG_OK 0
#define SC_LOG_WARNING 1
#define SC_LOG_ERROR 3

/* a message through the instance's FMI logger (the instance name is prefixed) */
void sc_log(const sc_ctx *ctx, int status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* the value reference of a variable by name in the table, or -1 (models resolve names once, at configure) */
int sc_vr(const char *name);

/* snprintf into ctx->msg; returns code (for `return sc_fail(ctx, SCM_ERR_PARAMETER, "...", ...)`) */
int sc_fail(sc_ctx *ctx, int code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

#endif
