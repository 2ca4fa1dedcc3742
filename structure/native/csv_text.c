/* CSV text of a block of doubles, each as C's and Python's "%.17g" (full precision: the
 * text reads back to the same double).
 *
 * Why not snprintf: glibc's printf formats a double by exact multi-precision arithmetic,
 * about 0.8 us a number, and a response file holds millions of them.  Here a number's 17
 * significant digits come from one rounding in extended precision (x87 long double, 64-bit
 * significand) of |v| times an exactly representable power of ten: the scaled value
 * q = |v| 10^p lies in [1e16, 1e17), its error is below 2^-7 (half an ulp at 2^57), so
 * rounding q to an integer is decided unless q is within 1/100 of a half.  Those rare ties
 * and near-ties, powers of ten beyond 10^27, and compilers without such a long double, go
 * to snprintf itself, as does every number when the process runs long double arithmetic at
 * a lowered precision or another rounding mode (fast_ok).  The digits are then laid out by
 * the rules of %g: fixed notation for decimal exponents -4 <= X < 17, else d.ddde+XX,
 * trailing zeros removed in both.
 * Non-finite values are written as Python writes them: nan, inf, -inf. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#if defined(LDBL_MANT_DIG) && LDBL_MANT_DIG == 64 && (defined(__x86_64__) || defined(__i386__))
#define FS_FAST_G17 1
static const char DIGITS2[201] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";
static const long double P10[28] = {
    1e0L,  1e1L,  1e2L,  1e3L,  1e4L,  1e5L,  1e6L,  1e7L,  1e8L,  1e9L,
    1e10L, 1e11L, 1e12L, 1e13L, 1e14L, 1e15L, 1e16L, 1e17L, 1e18L, 1e19L,
    1e20L, 1e21L, 1e22L, 1e23L, 1e24L, 1e25L, 1e26L, 1e27L};
#endif

/* 1 when long double arithmetic runs at its full 64-bit precision and rounds to nearest, as
 * the fast path assumes; a process that lowered the x87 precision (or changed the rounding
 * mode) gets snprintf for every number. */
static int fast_ok(void)
{
#ifdef FS_FAST_G17
    volatile long double one = 1.0L, eps = LDBL_EPSILON;
    return (long double)(one + eps) != one && FLT_ROUNDS == 1;
#else
    return 0;
#endif
}

/* "%.17g" of v into out (room for 32 bytes); its length.  fast: fast_ok(). */
static int g17(double v, char *out, int fast)
{
    char *o = out;
    if (v != v) {
        memcpy(out, "nan", 3);
        return 3;
    }
    if (v == 0.0) {
        if (signbit(v)) *o++ = '-';
        *o++ = '0';
        return (int)(o - out);
    }
    if (isinf(v)) {
        if (v < 0.0) *o++ = '-';
        memcpy(o, "inf", 3);
        return (int)(o - out) + 3;
    }
#ifdef FS_FAST_G17
    if (fast) {
        const double a = fabs(v);
        uint64_t bits, u;
        int b2, t, e10, p, nd, i, k;
        long double q, r, fr;
        unsigned char sig[sizeof(long double)];
        char d[18];
        memcpy(&bits, &a, sizeof bits);
        b2 = (int)(bits >> 52);  /* biased exponent: a in [2^(b2-1023), 2^(b2-1022)) */
        if (b2 == 0) goto slow;  /* subnormal */
        /* e10 = floor((b2 - 1023) log10 2) (78913 / 2^18 = log10 2 to 1e-7, exact for
         * |b2 - 1023| < 1650); floor(log10 a) is e10 or e10 + 1 */
        t = (b2 - 1023) * 78913;
        e10 = t >= 0 ? t >> 18 : -((-t + (1 << 18) - 1) >> 18);
        p = 16 - e10;
        if (p > 27 || p < -27) goto slow;
        q = p >= 0 ? (long double)a * P10[p] : (long double)a / P10[-p];
        if (q >= 1e17L) {
            ++e10;
            --p;
            if (p > 27 || p < -27) goto slow;
            q = p >= 0 ? (long double)a * P10[p] : (long double)a / P10[-p];
        }
        if (q < 1e16L || q >= 1e17L) goto slow;
        /* q + 2^63 has an ulp of 1: its significand is 2^63 + q rounded to an integer (to
         * nearest); a near-tie goes to snprintf, so the rounding is q's exact one */
        r = q + 9223372036854775808.0L;
        memcpy(sig, &r, sizeof sig);
        memcpy(&u, sig, sizeof u);
        u -= UINT64_C(9223372036854775808);
        fr = q - (long double)u;
        if (fabsl(fabsl(fr) - 0.5L) < 0.01L) goto slow;
        if (u >= UINT64_C(100000000000000000)) {  /* rounded up to 10^17 */
            u = UINT64_C(10000000000000000);
            ++e10;
        }
        /* 17 digits, two at a time */
        for (i = 16; i > 0; i -= 2) {
            const unsigned two = (unsigned)(u % 100u);
            u /= 100u;
            d[i] = DIGITS2[2 * two + 1];
            d[i - 1] = DIGITS2[2 * two];
        }
        d[0] = (char)('0' + (int)u);
        for (nd = 17; nd > 1 && d[nd - 1] == '0'; --nd) continue;
        if (v < 0.0) *o++ = '-';
        if (e10 < -4 || e10 >= 17) {
            int ex = e10 < 0 ? -e10 : e10;
            *o++ = d[0];
            if (nd > 1) {
                *o++ = '.';
                for (k = 1; k < nd; ++k) *o++ = d[k];
            }
            *o++ = 'e';
            *o++ = e10 < 0 ? '-' : '+';
            if (ex >= 100) *o++ = (char)('0' + ex / 100);
            *o++ = (char)('0' + (ex / 10) % 10);
            *o++ = (char)('0' + ex % 10);
        } else if (e10 >= 0) {
            for (k = 0; k <= e10; ++k) *o++ = d[k];
            if (nd > e10 + 1) {
                *o++ = '.';
                for (k = e10 + 1; k < nd; ++k) *o++ = d[k];
            }
        } else {
            *o++ = '0';
            *o++ = '.';
            for (k = 0; k < -e10 - 1; ++k) *o++ = '0';
            for (k = 0; k < nd; ++k) *o++ = d[k];
        }
        return (int)(o - out);
    }
slow:
#endif
    (void)fast;
    return snprintf(out, 32, "%.17g", v);
}

/* Rows r0 .. r0 + nr of a C-ordered block data [*, nc] as CSV lines ("%.17g" numbers joined
 * by commas, each line ending in a newline) into buf, which holds cap bytes; returns the
 * number of bytes written, or -1 when cap is too small (26 bytes a number suffice). */
long fs_csv_rows(const double *data, long nr, long nc, char *buf, long cap)
{
    long pos = 0, i, j;
    const int fast = fast_ok();
    for (i = 0; i < nr; ++i)
        for (j = 0; j < nc; ++j) {
            if (cap - pos < 33) return -1;
            pos += g17(data[i * nc + j], buf + pos, fast);
            buf[pos++] = j + 1 < nc ? ',' : '\n';
        }
    return pos;
}

/* For tests: 1 when the fast path is in use in this process. */
int fs_g17_fast(void)
{
    return fast_ok();
}
