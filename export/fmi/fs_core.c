/*
 * fs_core.c -- the translation unit that compiles the shared physics core into an FMU.
 *
 * boom_core.c (copied unchanged from structure/native at export time) is included here so
 * that its functions get hidden visibility whatever flags the build uses (fmpy compile adds
 * none): only the fmi2* / fmi3* functions are exported from the FMU's shared library.  The
 * system headers come first, outside the pragma, so that the C library keeps its default
 * visibility (a hidden reference to libc / libm would not link).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility push(hidden)
#endif

#include "boom_core.c"

#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif
