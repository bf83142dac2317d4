/*
 * What the test hosts (host.c, host3.c) need to load an FMU's shared library: dlopen, dlsym and dlerror from
 * <dlfcn.h>, and on Windows (their win64 builds with mingw-w64, run under wine by tests/test_fmu_platforms.py)
 * the same calls on the Windows API (LoadLibraryA, GetProcAddress), with sysconf's page size; and the hosts'
 * die (a message on stderr prefixed with HOST_NAME, which the including file defines, then exit status 3) and
 * sym (a library's function, or die naming it).
 */
#ifndef SC_TEST_DLCOMPAT_H
#define SC_TEST_DLCOMPAT_H
#ifdef _WIN32
#include <stdio.h>
#include <windows.h>
#define RTLD_NOW 0
#define RTLD_LOCAL 0
#define RTLD_DEFAULT NULL
#define _SC_PAGESIZE 0
static inline void *dlopen(const char *path, int flags) {
    (void)flags;
    return (void *)LoadLibraryA(path);
}
static inline void *dlsym(void *h, const char *name) { return h ? (void *)GetProcAddress((HMODULE)h, name) : NULL; }
static inline const char *dlerror(void) {
    static char buf[64];
    snprintf(buf, sizeof buf, "Windows error %lu", (unsigned long)GetLastError());
    return buf;
}
static inline long sysconf(int what) {
    (void)what;
    return 4096;
}
#else
#include <dlfcn.h>
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

static void die(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, HOST_NAME ": ");
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(3);
}

static void *sym(void *h, const char *name) {
    void *p = dlsym(h, name);
    if (!p) die("%s: %s", name, dlerror());
    return p;
}
#endif
