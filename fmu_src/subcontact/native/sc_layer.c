/*
 * What the FMI 2.0 and FMI 3.0 layers share (sc_layer.h).
 */
#include "sc_layer.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *const SC_STATUS_CATEGORY[SC_NSTATUS_CATEGORIES] = {"logStatusOK", "logStatusWarning",
                                                               "logStatusDiscard", "logStatusError",
                                                               "logStatusFatal"};

/* ---- model helpers (sc_model.h) ------------------------------------------------------------------ */
void sc_log(const sc_ctx *ctx, int status, const char *fmt, ...) {
    char line[SC_MSG_SIZE];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    sc_layer_log(ctx->instance, status, line);
}

int sc_fail(sc_ctx *ctx, int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(ctx->msg, sizeof ctx->msg, fmt, ap);
    va_end(ap);
    return code;
}

int sc_vr(const char *name) {
    for (unsigned int i = 0; i < SC_MODEL.nvars; i++)
        if (!strcmp(SC_MODEL.vars[i].name, name)) return (int)i;
    return -1;
}

/* ---- logging ------------------------------------------------------------------------------------ */
int sc_log_wants(const sc_log_filter *f, int status, int cat) {
    if (!f->on) return 0;
    if (status >= 3) return 1;   /* Error, Fatal */
    if (f->all) return 1;
    if (cat < 0) cat = status;
    return (f->mask >> cat) & 1u;
}

int sc_log_set(sc_log_filter *f, int logging_on, size_t n, const char *const categories[], const char *const names[],
               size_t n_names) {
    unsigned int mask = 0;
    int all = n == 0;
    for (size_t i = 0; i < n; i++) {
        const char *cat = categories[i];
        int known = 0;
        if (cat && !strcmp(cat, "logAll")) all = known = 1;
        for (size_t k = 0; k < n_names && cat && !known; k++)
            if (!strcmp(cat, names[k])) {
                mask |= 1u << k;
                known = 1;
            }
        if (!known) {   /* the categories before it apply (as the FMI 2 layer always did) */
            f->on = logging_on;
            f->all = all;
            f->mask = mask;
            return (int)i;
        }
    }
    f->on = logging_on;
    f->all = all;
    f->mask = mask;
    return -1;
}

char *sc_vformat(char *small, size_t n, const char **text, const char *fmt, va_list ap) {
    va_list again;
    va_copy(again, ap);
    int len = vsnprintf(small, n, fmt, ap);
    char *big = NULL;
    if (len >= (int)n) {
        big = (char *)malloc((size_t)len + 1);
        if (big) vsnprintf(big, (size_t)len + 1, fmt, again);
    }
    va_end(again);
    if (len < 0) small[0] = 0;
    *text = big ? big : small;
    return big;
}

void sc_state_list(char *buf, size_t size, unsigned int allowed, const char *const names[], int n_names) {
    size_t len = 0;
    buf[0] = 0;
    for (int i = 0; i < n_names; i++)
        if (allowed & (1u << i)) {
            int k = snprintf(buf + len, size - len, "%s%s", len ? ", " : "", names[i]);
            if (k < 0 || (size_t)k >= size - len) break;
            len += (size_t)k;
        }
}

/* ---- the variable table ---------------------------------------------------------------------- */
void sc_start_values(double *vals) {
    for (unsigned int i = 0; i < SC_MODEL.nvars; i++) vals[i] = SC_MODEL.vars[i].start;
}

int sc_check_parameters(sc_ctx *ctx) {
    for (unsigned int i = 0; i < SC_MODEL.nvars; i++) {
        const sc_var *v = &SC_MODEL.vars[i];
        double x = ctx->vals[i];
        if (v->causality != SC_PARAMETER) continue;
        if (!isfinite(x)) return sc_fail(ctx, 0, "'%s' must be a finite number, got %g", v->name, x);
        if (v->has_min && x < v->min)
            return sc_fail(ctx, 0, "'%s' = %.17g is below its minimum %.17g", v->name, x, v->min);
        if (v->has_max && x > v->max)
            return sc_fail(ctx, 0, "'%s' = %.17g is above its maximum %.17g", v->name, x, v->max);
    }
    return 1;
}

int sc_bad_input(const double *vals) {
    double s = 0.0;
    for (unsigned int i = 0; i < SC_MODEL.nvars; i++)
        if (SC_MODEL.vars[i].causality == SC_INPUT) s += vals[i];
    if (s - s == 0.0) return -1;      /* finite (else an input is not, or the sum overflowed) */
    for (unsigned int i = 0; i < SC_MODEL.nvars; i++)
        if (SC_MODEL.vars[i].causality == SC_INPUT && !isfinite(vals[i])) return (int)i;
    return -1;
}

double sc_grid_time(double t0, double t, double h) {
    double n = floor((t + h - t0) / h + 0.5);
    double tg = t0 + n * h;
    return fabs(tg - (t + h)) <= 1e-9 * h ? tg : t + h;
}

/* ---- FMU state -------------------------------------------------------------------------------- */
#define STATE_MAGIC 0x53435354u  /* "SCST" */

/* fixed-size fields, no padding; the values and the model's data follow */
typedef struct {
    uint32_t magic, format;
    uint64_t guid_hash;
    uint64_t size;               /* header + values + data, bytes */
    uint64_t checksum;           /* FNV-1a of everything after the header */
    uint32_t nvars, fmi_state;
    uint64_t data_size;
    double time, start_time;
    int32_t dirty, configured, failed, changes;
    uint32_t extra, reserved;
} StateHeader;

static uint64_t fnv1a(const unsigned char *p, size_t n, uint64_t h) {
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 0x100000001b3ull;
    }
    return h;
}
#define FNV_BASIS 0xcbf29ce484222325ull

static uint64_t guid_hash(void) {
    return fnv1a((const unsigned char *)SC_MODEL.guid, strlen(SC_MODEL.guid), FNV_BASIS);
}

size_t sc_state_size(void) {
    return sizeof(StateHeader) + SC_MODEL.nvars * sizeof(double) + SC_MODEL.impl->data_size;
}

void sc_state_capture(const sc_ctx *ctx, const sc_state_flags *f, uint32_t format, unsigned char *bytes) {
    StateHeader hd;
    memset(&hd, 0, sizeof hd);
    hd.magic = STATE_MAGIC;
    hd.format = format;
    hd.guid_hash = guid_hash();
    hd.size = sc_state_size();
    hd.nvars = SC_MODEL.nvars;
    hd.fmi_state = f->fmi_state;
    hd.extra = f->extra;
    hd.data_size = SC_MODEL.impl->data_size;
    hd.time = ctx->time;
    hd.start_time = ctx->start_time;
    hd.dirty = f->dirty;
    hd.configured = f->configured;
    hd.failed = f->failed;
    hd.changes = ctx->outputs_change_on_step;
    unsigned char *p = bytes + sizeof hd;
    memcpy(p, ctx->vals, SC_MODEL.nvars * sizeof(double));
    memcpy(p + SC_MODEL.nvars * sizeof(double), ctx->data, SC_MODEL.impl->data_size);
    hd.checksum = fnv1a(p, sc_state_size() - sizeof hd, FNV_BASIS);
    memcpy(bytes, &hd, sizeof hd);
}

const char *sc_state_problem(const unsigned char *b, size_t size, uint32_t format, uint32_t valid_states) {
    StateHeader hd;
    if (size < sizeof hd) return "shorter than a state's header";
    memcpy(&hd, b, sizeof hd);
    if (hd.magic != STATE_MAGIC) return "no state header (not bytes from the serialization of this FMU)";
    if (hd.format != format) return "another version of the state format (or a state of the other FMI version)";
    if (hd.guid_hash != guid_hash()) return "a state of another FMU (or of another build of this one)";
    if (hd.nvars != SC_MODEL.nvars || hd.data_size != SC_MODEL.impl->data_size || hd.size != sc_state_size())
        return "the sizes differ from this FMU's (another platform or build)";
    if (size != sc_state_size()) return "its length differs from the size its header gives";
    if (hd.checksum != fnv1a(b + sizeof hd, size - sizeof hd, FNV_BASIS)) return "damaged (checksum mismatch)";
    int valid = 0;
    for (int i = 0; i < 32; i++) valid |= hd.fmi_state == 1u << i && (valid_states & (1u << i));
    if (!valid) return "an unknown FMI state";
    if (!isfinite(hd.time) || !isfinite(hd.start_time)) return "a time that is not a finite number";
    if ((hd.dirty | hd.configured | hd.failed | hd.changes) & ~1) return "flags that are neither 0 nor 1";
    return NULL;
}

void sc_state_peek(const unsigned char *b, sc_state_flags *f, const void **data) {
    StateHeader hd;
    memcpy(&hd, b, sizeof hd);
    f->fmi_state = hd.fmi_state;
    f->extra = hd.extra;
    f->dirty = hd.dirty;
    f->configured = hd.configured;
    f->failed = hd.failed;
    f->changes = hd.changes;
    f->time = hd.time;
    f->start_time = hd.start_time;
    if (data) *data = b + sizeof hd + SC_MODEL.nvars * sizeof(double);
}

void sc_state_restore(sc_ctx *ctx, sc_state_flags *f, const unsigned char *b) {
    sc_state_peek(b, f, NULL);
    const unsigned char *p = b + sizeof(StateHeader);
    memcpy(ctx->vals, p, SC_MODEL.nvars * sizeof(double));
    memcpy(ctx->data, p + SC_MODEL.nvars * sizeof(double), SC_MODEL.impl->data_size);
    ctx->time = f->time;
    ctx->start_time = f->start_time;
    ctx->outputs_change_on_step = f->changes;
}

/* ---- the FMU-state store ---------------------------------------------------------------------- */
#define NODE_MAGIC 0x53435354u  /* "SCST": a state of this store */

sc_state_node *sc_store_find(const sc_state_store *st, const void *s) {
    for (sc_state_node *p = st->head; p; p = p->next)
        if ((const void *)p == s && p->magic == NODE_MAGIC) return p;
    return NULL;
}

static sc_state_node *store_new(sc_state_store *st) {
    sc_state_node *s = (sc_state_node *)st->alloc(1, sizeof(sc_state_node));
    if (!s) return NULL;
    s->bytes = (unsigned char *)st->alloc(1, sc_state_size());
    if (!s->bytes) {
        st->free_(s);
        return NULL;
    }
    s->magic = NODE_MAGIC;
    s->next = st->head;
    st->head = s;
    return s;
}

/* the state *state names (NULL: a new one); SC_STORE_UNKNOWN or SC_STORE_NO_MEMORY */
static int store_target(sc_state_store *st, void **state, sc_state_node **out) {
    if (*state) {
        *out = sc_store_find(st, *state);
        return *out ? SC_STORE_OK : SC_STORE_UNKNOWN;
    }
    *out = store_new(st);
    return *out ? SC_STORE_OK : SC_STORE_NO_MEMORY;
}

int sc_store_get(sc_state_store *st, void **state, const sc_ctx *ctx, const sc_state_flags *flags, uint32_t format) {
    sc_state_node *s;
    int r = store_target(st, state, &s);
    if (r != SC_STORE_OK) return r;
    sc_state_capture(ctx, flags, format, s->bytes);
    *state = s;
    return SC_STORE_OK;
}

int sc_store_set(const sc_state_store *st, const void *state, sc_ctx *ctx, sc_state_flags *flags, char *why,
                 size_t nwhy) {
    sc_state_node *s = sc_store_find(st, state);
    if (!s) return SC_STORE_UNKNOWN;
    const void *data;
    sc_state_peek(s->bytes, flags, &data);
    if (flags->configured && SC_MODEL.impl->check_state) {
        ctx->msg[0] = 0;
        if (SC_MODEL.impl->check_state(ctx, data) != SCM_OK) {
            snprintf(why, nwhy, "the state's model data is not consistent: %s", ctx->msg[0] ? ctx->msg : "(no message)");
            return SC_STORE_REFUSED;
        }
    }
    sc_state_restore(ctx, flags, s->bytes);
    return SC_STORE_OK;
}

int sc_store_free(sc_state_store *st, void **state) {
    if (!state || !*state) return SC_STORE_OK;
    sc_state_node *s = sc_store_find(st, *state);
    if (!s) return SC_STORE_UNKNOWN;
    for (sc_state_node **q = &st->head; *q; q = &(*q)->next)
        if (*q == s) {
            *q = s->next;
            break;
        }
    s->magic = 0;
    st->free_(s->bytes);
    st->free_(s);
    *state = NULL;
    return SC_STORE_OK;
}

void sc_store_free_all(sc_state_store *st) {
    sc_state_node *s = st->head;
    while (s) {
        sc_state_node *next = s->next;
        s->magic = 0;
        st->free_(s->bytes);
        st->free_(s);
        s = next;
    }
    st->head = NULL;
}

int sc_store_serialize(const sc_state_store *st, const void *state, unsigned char *out, size_t size, char *why,
                       size_t nwhy) {
    sc_state_node *s = sc_store_find(st, state);
    if (!s) return SC_STORE_UNKNOWN;
    if (!out) {
        snprintf(why, nwhy, "NULL buffer");
        return SC_STORE_REFUSED;
    }
    if (size < sc_state_size()) {
        snprintf(why, nwhy, "the buffer has %lu bytes, the state needs %lu", (unsigned long)size,
                 (unsigned long)sc_state_size());
        return SC_STORE_REFUSED;
    }
    memcpy(out, s->bytes, sc_state_size());
    return SC_STORE_OK;
}

int sc_store_deserialize(sc_state_store *st, void **state, const unsigned char *bytes, size_t size, uint32_t format,
                         uint32_t valid_states, unsigned int extra_bits, char *why, size_t nwhy) {
    if (*state && !sc_store_find(st, *state)) return SC_STORE_UNKNOWN;
    const char *problem = bytes ? sc_state_problem(bytes, size, format, valid_states) : "no bytes";
    if (!problem && extra_bits < 32) {
        sc_state_flags f;
        sc_state_peek(bytes, &f, NULL);
        if (f.extra >> extra_bits) problem = "clock bits of clocks this FMU lacks";
    }
    if (problem) {
        snprintf(why, nwhy, "%lu bytes that are not a state of this FMU (%s)", (unsigned long)size, problem);
        return SC_STORE_REFUSED;
    }
    sc_state_node *s;
    int r = store_target(st, state, &s);
    if (r != SC_STORE_OK) return r;
    memcpy(s->bytes, bytes, size);
    *state = s;
    return SC_STORE_OK;
}
