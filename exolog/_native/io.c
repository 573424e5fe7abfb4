/* The record layer: the MCAP message scanner (exolog/io/reader.py) and the JSON key
 * stripper and number parser of flat v1 messages (exolog/io/v1.py). */
#include <stdlib.h>

#include "exolog_native.h"

/* ------------------------------------------------------------------ the scanner */

#define ST_END 0   /* scanned to the end */
#define ST_STOP 1  /* a record runs past the end, or a message too short for its header */
#define ST_OTHER 2 /* a whole record that is not a message starts at the position */
#define MSG_HEAD 31 /* opcode, length, channel, sequence, log_time */

static uint64_t u64le(const uint8_t *a) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    uint64_t v;
    memcpy(&v, a, 8); /* one unaligned load */
    return v;
#else
    uint64_t v = 0;
    for (int i = 7; i >= 0; --i) v = (v << 8) | a[i];
    return v;
#endif
}

/* scan_messages: messages from a[pos] on into cids/lts/offs/lens from entry n on,
 * while the records are messages; state[0] = the position reached, state[1] = the
 * messages so far. Returns the status. */
EXO_API int64_t exo_scan_messages(const uint8_t *a, int64_t size, int64_t pos, int64_t n,
                                  int64_t *cids, uint64_t *lts, int64_t *offs,
                                  int64_t *lens, int64_t *state) {
    int64_t status = ST_END;
    while (pos < size) {
        if (size - pos < 9) {
            status = ST_STOP;
            break;
        }
        uint64_t ln = u64le(a + pos + 1);
        if (ln > (uint64_t)(size - pos - 9)) {
            status = ST_STOP;
            break;
        }
        if (a[pos] != 5) {
            status = ST_OTHER;
            break;
        }
        if (ln < MSG_HEAD - 9) {
            status = ST_STOP;
            break;
        }
        int64_t nxt = pos + 9 + (int64_t)ln;
        cids[n] = (int64_t)a[pos + 9] | ((int64_t)a[pos + 10] << 8);
        lts[n] = u64le(a + pos + 15);
        offs[n] = pos + MSG_HEAD;
        lens[n] = nxt - pos - MSG_HEAD;
        n += 1;
        pos = nxt;
    }
    state[0] = pos;
    state[1] = n;
    return status;
}

/* ------------------------------------------------------------ flat JSON messages */

/* exolog.io.v1.MAX_NUMBER_BYTES: a longer number token is left to the general path. */
#define MAX_NUMBER_BYTES 100

static int64_t skip_ws(const uint8_t *s, int64_t p, int64_t e) {
    while (p < e && (s[p] == 32 || s[p] == 9 || s[p] == 10 || s[p] == 13)) ++p;
    return p;
}

static int is_digit(uint8_t c) { return c >= '0' && c <= '9'; }

static int is_number_char(uint8_t c) {
    return is_digit(c) || c == '-' || c == '+' || c == '.' || c == 'e' || c == 'E';
}

/* The end of the value token at p (null, or a run of number characters starting with
 * '-' or a digit), or -1. */
static int64_t token_end(const uint8_t *s, int64_t p, int64_t e) {
    if (p >= e) return -1;
    if (s[p] == 'n') {
        if (e - p >= 4 && s[p + 1] == 'u' && s[p + 2] == 'l' && s[p + 3] == 'l') return p + 4;
        return -1;
    }
    if (s[p] != '-' && !is_digit(s[p])) return -1;
    while (p < e && is_number_char(s[p])) ++p;
    return p;
}

static const double POW10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                 1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* The value of the token s[p:q] as Python reads it: null is NaN, an integer is
 * float(int(text)) (so -0 is 0.0, as json.loads reads it), any other number
 * float(text). Returns 0 if the token is not a JSON number of at most
 * MAX_NUMBER_BYTES bytes. */
static int parse_number(const uint8_t *s, int64_t p, int64_t q, double *out) {
    if (q - p == 4 && s[p] == 'n') {
        *out = NAN;
        return 1;
    }
    if (q - p > MAX_NUMBER_BYTES) return 0;
    /* The JSON grammar: -?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][-+]?[0-9]+)? */
    int64_t i = p;
    int neg = s[i] == '-';
    i += neg;
    if (i >= q || !is_digit(s[i])) return 0;
    int64_t int_at = i;
    if (s[i] == '0') ++i;
    else while (i < q && is_digit(s[i])) ++i;
    int64_t int_end = i, frac_at = i, frac_end = i;
    if (i < q && s[i] == '.') {
        frac_at = ++i;
        while (i < q && is_digit(s[i])) ++i;
        if (i == frac_at) return 0;
        frac_end = i;
    }
    int64_t exp10 = 0;
    int has_exp = 0;
    if (i < q && (s[i] == 'e' || s[i] == 'E')) {
        has_exp = 1;
        ++i;
        int eneg = 0;
        if (i < q && (s[i] == '+' || s[i] == '-')) eneg = s[i++] == '-';
        int64_t at = i;
        while (i < q && is_digit(s[i])) {
            if (exp10 < 100000) exp10 = exp10 * 10 + (s[i] - '0'); /* past it: 0 or inf */
            ++i;
        }
        if (i == at) return 0;
        if (eneg) exp10 = -exp10;
    }
    if (i != q) return 0;
    int integer = frac_end == frac_at && !has_exp;
    /* The significant digits (integer and fraction parts) and their power of ten. */
    char digits[MAX_NUMBER_BYTES + 32];
    int nd = 0;
    uint64_t w = 0;
    for (int64_t j = int_at; j < frac_end; ++j) {
        if (j == int_end) j = frac_at;
        if (j >= frac_end) break;
        if (nd == 0 && s[j] == '0') continue; /* leading zeros */
        digits[nd++] = (char)s[j];
        if (nd <= 19) w = w * 10 + (uint64_t)(s[j] - '0');
    }
    int64_t e10 = exp10 - (frac_end - frac_at);
    double v;
    if (nd == 0) {
        v = 0.0;
    } else if (nd <= 19 && w <= (UINT64_C(1) << 53) && e10 >= -22 && e10 <= 22) {
        /* Both operands exact: one correctly rounded operation (Clinger's fast path). */
        v = e10 < 0 ? (double)w / POW10[-e10] : (double)w * POW10[e10];
    } else {
        /* Correctly rounded by strtod; written without a decimal point, so that no
         * locale's decimal separator can change the reading. */
        int m = nd;
        digits[m++] = 'e';
        int64_t x = e10;
        if (x < 0) {
            digits[m++] = '-';
            x = -x;
        }
        char rev[24];
        int r = 0;
        do {
            rev[r++] = (char)('0' + x % 10);
            x /= 10;
        } while (x);
        while (r) digits[m++] = rev[--r];
        digits[m] = 0;
        v = strtod(digits, NULL);
    }
    if (neg && !(integer && v == 0.0)) v = -v;
    *out = v;
    return 1;
}

/* _keys: the keys of the flat message src[pos:end] ({"k1": v1, ...}, JSON whitespace
 * between tokens, no escapes in keys, each value null or a run of number characters
 * starting with '-' or a digit): their offsets and lengths in src (at most cap).
 * Returns how many, 0 if the message is not of that form. */
EXO_API int64_t exo_json_keys(const uint8_t *src, int64_t pos, int64_t end, int64_t *kpos,
                              int64_t *klen, int64_t cap) {
    int64_t p = skip_ws(src, pos, end);
    if (p >= end || src[p] != '{') return 0;
    p = skip_ws(src, p + 1, end);
    int64_t nk = 0;
    for (;;) {
        if (p >= end || src[p] != '"') return 0;
        int64_t q = ++p;
        while (q < end && src[q] != '"') {
            if (src[q] == '\\') return 0;
            ++q;
        }
        if (q >= end || nk >= cap) return 0;
        kpos[nk] = p;
        klen[nk] = q - p;
        ++nk;
        p = skip_ws(src, q + 1, end);
        if (p >= end || src[p] != ':') return 0;
        p = token_end(src, skip_ws(src, p + 1, end), end);
        if (p < 0) return 0;
        p = skip_ws(src, p, end);
        if (p >= end) return 0;
        if (src[p] == ',') {
            p = skip_ws(src, p + 1, end);
            continue;
        }
        if (src[p] == '}' && skip_ws(src, p + 1, end) == end) return nk;
        return 0;
    }
}

/* _values: messages i = 0..n-1 (src[offs[i]:offs[i] + lens[i]]), each with exactly
 * the nk keys at kpos/klen in that order, their values into out[k * n + i]
 * (parse_number). Returns 1, or 0 if a message is not of that form. */
EXO_API int64_t exo_json_values(const uint8_t *src, const int64_t *offs,
                                const int64_t *lens, int64_t n, const int64_t *kpos,
                                const int64_t *klen, int64_t nk, double *out) {
    for (int64_t i = 0; i < n; ++i) {
        int64_t e = offs[i] + lens[i];
        int64_t p = skip_ws(src, offs[i], e);
        if (p >= e || src[p] != '{') return 0;
        p = skip_ws(src, p + 1, e);
        for (int64_t k = 0; k < nk; ++k) {
            int64_t kl = klen[k];
            if (p >= e || src[p] != '"' || e - (p + 1) <= kl || src[p + 1 + kl] != '"')
                return 0;
            if (kl && memcmp(src + p + 1, src + kpos[k], (size_t)kl) != 0) return 0;
            p = skip_ws(src, p + kl + 2, e);
            if (p >= e || src[p] != ':') return 0;
            p = skip_ws(src, p + 1, e);
            int64_t q = token_end(src, p, e);
            if (q < 0 || !parse_number(src, p, q, out + k * n + i)) return 0;
            p = skip_ws(src, q, e);
            if (p >= e) return 0;
            if (k + 1 < nk) {
                if (src[p] != ',') return 0;
                p = skip_ws(src, p + 1, e);
            } else if (src[p] != '}' || skip_ws(src, p + 1, e) != e) {
                return 0;
            }
        }
    }
    return 1;
}

/* --------------------------------------------------- alignment (exolog/io/align.py) */

/* rint (half to even, the default rounding mode) without a libm call: adding and
 * taking away 2**52 rounds to an integer; from 2**52 on every double is one. */
static double round_even(double x) {
    if (!(fabs(x) < 0x1p52)) return x;
    const double big = copysign(0x1p52, x);
    return (x + big) - big;
}

/* A stamp minus a base as numpy's int64 subtraction gives it (wrapping, not UB). */
static int64_t sub_wrap(int64_t a, int64_t b) { return (int64_t)((uint64_t)a - (uint64_t)b); }

/* _slots: idx[i] = rint((times[i] - base) / period) of the sorted stamps; facts[0] the
 * stamps sharing their slot with the one before, facts[1] the first of them (-1: none),
 * facts[2] 1 if the stamps are on the grid (no two different stamps share a slot, no
 * slot is skipped between stamps less than 1.5 periods apart), else 0. Returns the
 * largest |times[i] - base - idx[i] * period| (0 without stamps). */
EXO_API double exo_slots(const int64_t *times, int64_t n, int64_t base, double period,
                         int64_t *idx, int64_t *facts) {
    double jitter = 0.0;
    int64_t dups = 0, first = -1, on_grid = 1;
    const double near = 1.5 * period;
    for (int64_t i = 0; i < n; ++i) {
        const double rel = (double)sub_wrap(times[i], base);
        idx[i] = (int64_t)round_even(rel / period);
        const double d = fabs(rel - (double)idx[i] * period);
        if (d > jitter) jitter = d;
        if (i) {
            const int64_t di = idx[i] - idx[i - 1];
            const int64_t dt = sub_wrap(times[i], times[i - 1]);
            if (di == 0) {
                if (!dups) first = i;
                ++dups;
                if (dt != 0) on_grid = 0;
            } else if (di > 1 && (double)dt < near) {
                on_grid = 0;
            }
        }
    }
    facts[0] = dups;
    facts[1] = first;
    facts[2] = on_grid;
    return jitter;
}

/* _value_facts: of v[0..n-1], facts[0] NaN count and facts[1] the first; facts[2]
 * values outside [lo, hi] or infinite (set to NaN here) and facts[3] the first; facts[4]
 * values >= sat afterwards (none if sat is NaN) and facts[5] the first (-1: none).
 * Returns the first out-of-range value as it was (0 if none). */
EXO_API double exo_value_facts(double *v, int64_t n, double lo, double hi, double sat,
                               int64_t *facts) {
    int64_t nan_n = 0, nan_at = -1, bad_n = 0, bad_at = -1, sat_n = 0, sat_at = -1;
    double example = 0.0;
    /* First, without branches: usually every value is in range. */
    int64_t fine = 0;
    for (int64_t i = 0; i < n; ++i) {
        const double x = v[i];
        fine += (x >= lo) & (x <= hi) & (fabs(x) < INFINITY);
        sat_n += x >= sat;
    }
    if (fine == n) {
        for (int64_t i = 0; sat_n && i < n; ++i) {
            if (v[i] >= sat) {
                sat_at = i;
                break;
            }
        }
        facts[0] = 0;
        facts[1] = -1;
        facts[2] = 0;
        facts[3] = -1;
        facts[4] = sat_n;
        facts[5] = sat_at;
        return 0.0;
    }
    sat_n = 0;
    for (int64_t i = 0; i < n; ++i) {
        const double x = v[i];
        if (isnan(x)) {
            if (!nan_n++) nan_at = i;
            continue;
        }
        if (x < lo || x > hi || isinf(x)) {
            if (!bad_n++) {
                bad_at = i;
                example = x;
            }
            v[i] = NAN;
            continue;
        }
        if (x >= sat && !sat_n++) sat_at = i;
    }
    facts[0] = nan_n;
    facts[1] = nan_at;
    facts[2] = bad_n;
    facts[3] = bad_at;
    facts[4] = sat_n;
    facts[5] = sat_at;
    return example;
}

/* _interp_short_gaps: v (at the sorted times tp[0..m-1]) on the increasing grid
 * g[0..n-1]: linear between two samples at most max_dt apart, v[m-1] on the last
 * sample's time, NaN elsewhere (outside the samples or across a longer interval);
 * ok[k] says slot k has a value. */
EXO_API void exo_interp_short_gaps(const double *tp, int64_t m, const double *g, int64_t n,
                                   const double *v, double max_dt, double *out,
                                   uint8_t *ok) {
    int64_t j = -1; /* the last sample at or before g[k] */
    for (int64_t k = 0; k < n; ++k) {
        const double t = g[k];
        while (j + 1 < m && tp[j + 1] <= t) ++j;
        const int inside = j >= 0 && t <= tp[m - 1];
        double a = NAN;
        int have = 0;
        if (inside && j == m - 1) {
            a = v[m - 1];
            have = 1;
        } else if (inside && m > 1) {
            const int64_t jj = j < m - 2 ? j : m - 2;
            const double ta = tp[jj], dt = tp[jj + 1] - ta;
            if (dt <= max_dt) {
                const double w = (t - ta) / (dt > 0 ? dt : 1.0);
                const double va = v[jj], vb = v[jj + 1];
                a = va + w * (vb - va);
                have = 1;
            }
        }
        out[k] = a;
        ok[k] = (uint8_t)have;
    }
}

/* _backwards: how many stamps are smaller than the one before; facts[0] that count,
 * facts[1] the index of the first (-1: none). */
EXO_API void exo_backwards(const int64_t *times, int64_t n, int64_t *facts) {
    int64_t count = 0, first = -1;
    for (int64_t i = 1; i < n; ++i) {
        if (times[i] < times[i - 1] && !count++) first = i;
    }
    facts[0] = count;
    facts[1] = first;
}
