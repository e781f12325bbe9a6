#include <math.h>
/* GCC's x86 builtins, not <immintrin.h>: parsing that header was a third of the compile */
typedef double vd __attribute__((vector_size(32)));
typedef long long vl __attribute__((vector_size(32)));
typedef unsigned long long vu __attribute__((vector_size(32)));
#define LANES 4
/* MXCSR's flush-to-zero and denormals-are-zero bits, set while a kernel runs: XLA on the CPU
   computes with both (x * 2 of a subnormal x is 0 there), and the C must round as it does */
#define FLUSH_SUBNORMALS 0x8040u
static inline vd bd(double x) { return (vd){x, x, x, x}; }
static inline vl bl(long long x) { return (vl){x, x, x, x}; }
static inline vd seld(vl m, vd a, vd b) { return (vd)((m & (vl)a) | (~m & (vl)b)); }
static inline vl sell(vl m, vl a, vl b) { return (m & a) | (~m & b); }
static inline int any(vl m) { return __builtin_ia32_movmskpd256((vd)m) != 0; }
static inline vd ldd(const double *p) { vd v; __builtin_memcpy(&v, p, sizeof v); return v; }
static inline vl ldl(const long long *p) { vl v; __builtin_memcpy(&v, p, sizeof v); return v; }
static inline void std_(double *p, vd v) { __builtin_memcpy(p, &v, sizeof v); }
static inline void stl(long long *p, vl v) { __builtin_memcpy(p, &v, sizeof v); }
/* NaN propagates; max(+0, −0) = +0 and min(+0, −0) = −0 (the bits and/or'd), as XLA */
static inline vd vmax(vd a, vd b) {
  return seld(a == b, (vd)((vl)a & (vl)b), seld((a > b) | (a != a), a, b));
}
static inline vd vmin(vd a, vd b) {
  return seld(a == b, (vd)((vl)a | (vl)b), seld((a < b) | (a != a), a, b));
}
static inline vl lmax(vl a, vl b) { return sell(a > b, a, b); }
static inline vl lmin(vl a, vl b) { return sell(a < b, a, b); }
static inline vd vabs(vd a) { return (vd)((vl)a & bl(0x7fffffffffffffffLL)); }
static inline vd vsqrt(vd a) { return __builtin_ia32_sqrtpd256(a); }
static inline vd vfloor(vd a) { return __builtin_ia32_roundpd256(a, 0x09); } /* down */
static inline vd vceil(vd a) { return __builtin_ia32_roundpd256(a, 0x0A); } /* up */
static inline vd vrint(vd a) { return __builtin_ia32_roundpd256(a, 0x08); } /* to even */
static inline vd vsign(vd a) { /* ±0 keeps its sign; a subnormal is a zero (DAZ, as XLA) */
  vd zero = (vd)((vl)a & bl((long long)0x8000000000000000ULL));
  return seld(a != a, a, seld(a > 0, bd(1.0), seld(a < 0, bd(-1.0), zero)));
}
#define LANEWISE1(NAME, F) \
  static inline vd NAME(vd a) { vd r; for (int i = 0; i < LANES; i++) r[i] = F(a[i]); return r; }
#define LANEWISE2(NAME, F) \
  static inline vd NAME(vd a, vd b) { \
    vd r; for (int i = 0; i < LANES; i++) r[i] = F(a[i], b[i]); return r; }
LANEWISE1(vround_away, round)
LANEWISE2(vnextafter, nextafter)
/* fmod exactly as libm's, vectorised where the quotient is below 2^24 and both operands are
   normal and moderate (wrap_angle's rem: 15 % of a modulated-law step as four libm calls).
   r = |x| − n|y|, n = trunc(|x|/|y|), with n|y| as p + e exactly (Dekker's product, |y| split
   by Veltkamp): |x| − p is exact (Sterbenz) and so is r, a representable result; a quotient
   rounded up to the next integer leaves r in [−|y|, 0), put back by one |y|. Other lanes
   (zero, subnormal, huge, infinite or NaN operands, large quotients) call libm. */
static inline vd vfmod(vd a, vd b) {
  const vl mag = bl(0x7fffffffffffffffLL);
  vl ea = (vl)(((vu)a >> 52) & (vu)bl(0x7ff)), eb = (vl)(((vu)b >> 52) & (vu)bl(0x7ff));
  vl a_zero = ((vl)a & mag) == bl(0);
  vl fast = (eb >= bl(124)) & (eb <= bl(1923))
            & (a_zero | ((ea >= bl(124)) & (ea - eb <= bl(23))));
  vd ax = vabs(a), ay = vabs(b);
  vd n = __builtin_ia32_roundpd256(ax / ay, 0x0B); /* toward zero */
  vd c = bd(134217729.0) * ay, hi = c - (c - ay), lo = ay - hi;
  vd p = n * ay, e = (n * hi - p) + n * lo;
  vd r = (ax - p) - e;
  r = seld(r < bd(0.0), r + ay, r);
  r = (vd)(((vl)r & mag) | ((vl)a & ~mag)); /* the sign of x */
  if (__builtin_expect(__builtin_ia32_movmskpd256((vd)fast) != 0xF, 0))
    for (int i = 0; i < LANES; i++)
      if (!fast[i]) r[i] = fmod(a[i], b[i]);
  return r;
}
