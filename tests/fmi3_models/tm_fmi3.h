/* Types of the test FMUs' variable and clock tables (tm_fmi3.c runs them). */
#ifndef TM_FMI3_H
#define TM_FMI3_H
#include "fmi3Functions.h"

enum { TM_PARAMETER, TM_INPUT, TM_OUTPUT, TM_INDEPENDENT, TM_STRUCTURAL };

typedef struct {
    unsigned int vr;
    const char *name;
    int causality;
    int first;                  /* index of the first element in the value vector */
    int size;                   /* 1 for a scalar */
    unsigned int clock;         /* vr of the clock the variable belongs to, 0: none */
} TmVar;

typedef struct {
    unsigned int vr;
    const char *name;
    unsigned int interval_vr;   /* 'fixed': the parameter holding the interval; 0: 'constant' */
    double constant_interval;
} TmClock;

#endif
