"""Every kernel gives one answer in both tiers: its C function and its Python twin.

The C (exolog/_native/*.c, built at install time) runs wherever the library is
built; the Python tier (plain Python, ``struct``, ``re`` or numpy) without it or
with ``EXOLOG_NO_NATIVE=1``. Each pair is compared here, bit for bit, on inputs
chosen for their edges: truncated chunks and short records, JSON with spaces, NaN
tokens and near misses of the fast path, NaN and subnormal samples, blocks with zero
entries. Where two NaNs meet, IEEE 754 leaves which one comes out (and so its sign)
to the implementation: those cases compare with ``same_but_nan_signs``.
"""

from __future__ import annotations

import json
import math
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from exolog import _native
from exolog.analysis.energy import air as energy_air
from exolog.dynamics import controllers, plant, simulate
from exolog.dynamics.params import ModelParams
from exolog.analysis.identify import didim, idim
from exolog.filters import (_lag_kernel, _lag_mse_kernel, _sosfilt_inplace_py, lowpass_sos,
                            sosfilt_zi)
from exolog.io import align, reader, v1

def compiled(k: _native.Native):
    """The compiled side of a kernel: its C function."""
    if k.c is None:
        pytest.skip("EXOLOG_NO_NATIVE=1: the compiled kernels are off")
    return k.c


def test_the_compiled_kernels_are_in_use() -> None:
    """The install built the C kernels from these sources (CI's compiler is there)."""
    if _native._DISABLED:
        pytest.skip("EXOLOG_NO_NATIVE=1")
    assert _native.available(), "the C kernels are not built: pip install . (see setup.py)"


def same(a, b) -> None:
    """Equal bit for bit (NaN and the sign of zero included), dtype too."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()


def both_tiers(kernel: _native.Native, run, *args) -> None:
    """``run(f, *args)`` with the Python tier and with the C function: the same outputs.

    ``run`` calls ``f`` on fresh output arrays and returns what to compare (the
    return value and the outputs), each held to :func:`same`.
    """
    py, c = run(kernel.python, *args), run(compiled(kernel), *args)
    assert len(py) == len(c)
    for a, b in zip(py, c):
        same(a, b)


# -- the MCAP scanner ---------------------------------------------------------------------
def message(cid: int, seq: int, t: int, data: bytes) -> bytes:
    return struct.pack("<BQHIQ", 5, 22 + len(data), cid, seq, t) + data


def channel_record() -> bytes:
    body = struct.pack("<HH", 3, 1) + struct.pack("<I", 4) + b"/x/y" + struct.pack("<I", 4) \
        + b"json" + struct.pack("<I", 0)
    return struct.pack("<BQ", 4, len(body)) + body


def scan_both(buf: bytes) -> None:
    """Walk ``buf`` as the reader does (resuming after other records) in both tiers."""
    a = np.frombuffer(buf, np.uint8)
    cap = len(buf) // 31 + 1
    runs = []
    for scan in (reader._scan.python, compiled(reader._scan)):
        arrs = [np.zeros(cap, np.int64), np.zeros(cap, np.uint64), np.zeros(cap, np.int64),
                np.zeros(cap, np.int64)]
        state = np.zeros(2, np.int64)
        steps, pos, n = [], 0, 0
        while True:
            status = scan(a, len(a), pos, n, *arrs, state)
            pos, n = int(state[0]), int(state[1])
            steps.append((pos, n, int(status)))
            if status != 2:
                break
            pos += 9 + struct.unpack_from("<Q", buf, pos + 1)[0]
        runs.append((steps, arrs))
    (s1, a1), (s2, a2) = runs
    assert s1 == s2
    for x, y in zip(a1, a2):
        same(x, y)


def test_scanner_tiers_agree_on_whole_cut_and_odd_chunks() -> None:
    rng = np.random.default_rng(14)
    msgs = [message(int(rng.integers(0, 65536)), int(rng.integers(0, 2**32)),
                    int(rng.integers(0, 2**64, dtype=np.uint64)),
                    bytes(rng.integers(0, 256, int(rng.integers(0, 80)), dtype=np.uint8)))
            for _ in range(300)]
    whole = b"".join(msgs[:150]) + channel_record() + b"".join(msgs[150:])
    scan_both(whole)
    scan_both(b"")
    for cut in (1, 8, 9, 20, 30, 31, 32, len(whole) // 2, len(whole) - 1):
        scan_both(whole[:cut])  # a chunk cut inside a header, a record, or at a boundary
    short = struct.pack("<BQ", 5, 10) + bytes(10)  # a message too short for its header
    scan_both(msgs[0] + short + msgs[1])
    scan_both(msgs[0] + struct.pack("<BQ", 5, 2**64 - 1) + bytes(40))  # absurd length
    scan_both(msgs[0] + struct.pack("<BQ", 0x80, 3) + b"abc" + msgs[1])  # private record


# -- the JSON key stripper ---------------------------------------------------------------
def values_both(messages: list[bytes], gap: int = 0) -> int:
    """Both tiers on one group (message bytes ``gap`` bytes apart, as in a chunk): the
    keys of the first message, then the values of all; returns the keys found (0:
    not the fast path's form)."""
    buf, offs = b"", []
    for m in messages:
        buf += b"\x05" * gap
        offs.append(len(buf))
        buf += m
    src = np.frombuffer(buf, np.uint8)
    offs_a = np.array(offs, np.int64)
    lens = np.array([len(m) for m in messages], np.int64)
    cap = len(messages[0]) // 4 + 1
    found = []
    for keys in (v1._keys.python, compiled(v1._keys)):
        kpos, klen = np.zeros(cap, np.int64), np.zeros(cap, np.int64)
        nk = keys(src, offs[0], offs[0] + lens[0], kpos, klen, cap)
        found.append((nk, kpos[:nk], klen[:nk]))
    (nk, kpos, klen), (nk2, kpos2, klen2) = found
    assert nk == nk2, messages[:3]
    same(kpos, kpos2)
    same(klen, klen2)
    if not nk:
        return 0
    outs = []
    for values in (v1._values.python, compiled(v1._values)):
        out = np.full(nk * len(messages), -7.0)
        outs.append((values(src, offs_a, lens, len(messages), kpos, klen, nk, out), out))
    (ok, out), (ok2, out2) = outs
    assert ok == ok2, messages[:3]
    if ok:
        same(out, out2)
        # ... and each number is what json.loads reads (the general path's numbers)
        pairs = [json.loads(m, strict=False, object_pairs_hook=lambda kv: [v for _, v in kv])
                 for m in messages]
        want = [[math.nan if v is None else float(v) for v in row] for row in pairs]
        same(out, np.array(want, np.float64).T.ravel())
    return nk if ok else 0


def rows(n: int, **dumps) -> list[bytes]:
    rng = np.random.default_rng(n)
    return [json.dumps({"angle_rad": float(rng.normal()), "omega_rad_s": -0.0,
                        "p1_bar": None, "n": int(rng.integers(-5, 5))}, **dumps).encode()
            for _ in range(n)]


@pytest.mark.parametrize("group, fast", [
    (rows(50, separators=(",", ":")), True),           # compact
    (rows(50), True),                                   # json.dumps' default spacing
    (rows(20, indent=2), True),                         # newlines and indents
    ([b' \t{ "a" :1e-3 ,"b":\r\n-2E+5 }\n '] * 3, True),
    ([b'{"a":1}'], True),
    ([b'{"a":NaN,"b":1}', b'{"a":1,"b":2}'], False),      # NaN tokens: the general path
    ([b'{"a":1,"b":2}', b'{"a":Infinity,"b":2}'], False),
    ([b'{"a":1,"b":2}', b'{"b":1,"a":2}'], False),        # another key order
    ([b'{"a":1,"b":2}', b'{"a":1}'], False),              # a key missing
    ([b'{"a":1}', b'{"a":1,"b":2}'], False),              # a key more
    ([b'{"a":1,"a":2}'] * 2, True),                     # duplicate keys (the caller refuses)
    ([b'{"a\\"b":1}'], False),                           # an escape in a key
    ([b'{"\xc3\xa9":1}', b'{"\xc3\xa9":2}'], True),       # UTF-8 keys
    ([b'{"a":"x"}'], False), ([b'{"a":true}'], False), ([b'{"a":{"b":1}}'], False),
    ([b'{"a":1}x'], False), ([b'{"a":1},{"a":2}'], False), ([b'{"a":1,}'], False),
    ([b"{}"], False), ([b"{"], False), ([b""], False), ([b'{"a":1'], False),
    ([b'{"a":nul}'], False), ([b'{"a":nullx}'], False), ([b'{"a":-}'], False),
    ([b'{"a":1}', b'{"a":1}\x00{"a":2}'], False),       # the separator byte in a message
    ([b'{"a\x00":1}', b'{"a\x00":2}'], True),            # ... and in a key
    ([b'{"a":1}'] * 3 + [b'{"a":2} ,'], False),
])
def test_values_tiers_agree(group: list[bytes], fast: bool) -> None:
    assert (values_both(group) > 0) == fast
    values_both(group, gap=31)


def test_values_tiers_agree_on_mutated_messages() -> None:
    # Random edits of a spaced group near the fast path's edges, each in both tiers.
    rng = np.random.default_rng(2026)
    base = rows(6)
    alphabet = np.frombuffer(b' \t\n{}":,-+.eE0123456789nulNaI\\x\x00', np.uint8)
    taken = 0
    for _ in range(300):
        group = [bytearray(m) for m in base]
        for _ in range(int(rng.integers(1, 3))):
            m = group[int(rng.integers(len(group)))]
            i = int(rng.integers(len(m) + 1))
            op = int(rng.integers(3))
            if op == 0:
                m[i:i] = bytes([int(rng.choice(alphabet))])
            elif op == 1 and i < len(m):
                del m[i]
            elif i < len(m):
                m[i] = int(rng.choice(alphabet))
        taken += values_both([bytes(m) for m in group]) > 0
    assert 0 < taken < 300  # both outcomes were exercised


def number_tokens(seed: int) -> list[bytes]:
    """Numbers as loggers write them and as they may: shortest reprs of any double,
    %.Ne forms, long mantissas, integers past 2**53 and 2**64, huge exponents."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**64, 400, dtype=np.uint64).view(np.float64)
    toks = [repr(float(x)) for x in bits if np.isfinite(x)]
    toks += [f"{float(rng.normal()) * 10.0 ** int(rng.integers(-30, 30)):.{int(rng.integers(0, 25))}e}"
             for _ in range(200)]
    toks += [("".join(map(str, rng.integers(0, 10, int(rng.integers(1, 40))))).lstrip("0")
              or "0") + "." + "".join(map(str, rng.integers(0, 10, int(rng.integers(1, 40)))))
             + f"e{int(rng.integers(-400, 400))}" for _ in range(200)]
    toks += [str(int(rng.integers(0, 2**63)) * int(rng.integers(1, 10**6))) for _ in range(50)]
    toks += ["0", "-0", "0.0", "-0.0", "0e0", "-0e-0", "0e999999", "1e400", "-1e400",
             "1e-400", "4.9e-324", "2.4703282292062327e-324", "2.4703282292062328e-324",
             "2.2250738585072011e-308", "1.7976931348623157e308", "1.7976931348623159e308",
             "9007199254740993", "9007199254740992.5", "18446744073709551617",
             "123456789012345678901234567890", "1E+2", "1e-00001", "0.1", "-5",
             "1" + "0" * 99, "1" + "0" * 100, "1." + "0" * 97 + "1"]
    return [t.encode() for t in toks]


def test_number_tiers_agree_with_python_float() -> None:
    toks = [t for seed in (1, 2) for t in number_tokens(seed)]
    for t in toks:  # one message per number
        msgs = [b'{"x": ' + t + b', "y":null}', b'{"x":' + t + b',"y":-0}']
        nk = values_both(msgs)
        assert nk == (2 if len(t) <= v1.MAX_NUMBER_BYTES else 0), t
    # Not JSON numbers (Python's float() reads some): never the fast path.
    for t in (b"01", b"-01", b"1.", b".5", b"+1", b"-", b"1e", b"1e+", b"1.e5", b"0x10",
              b"1_000", b"--1", b"1-2", b"1.2.3", b"1e5e5", b"NaN", b"-Infinity", b"inf"):
        assert values_both([b'{"x":' + t + b"}"]) == 0, t


# -- alignment: nearest slots, value checks, power interpolation -------------------------
def test_slot_tiers_agree() -> None:
    rng = np.random.default_rng(7)
    t0 = 1_717_243_200_000_000_000
    on = t0 + np.arange(3000) * 10_000_000 + rng.integers(-2_000_000, 2_000_000, 3000)
    jitter = np.sort(t0 + rng.integers(0, 30_000_000_000, 3000))
    dup = np.sort(np.concatenate([on, on[::50], on[::70] + 1]))  # repeats, and shared slots
    gap = np.concatenate([on[:1000], on[1300:]])
    cases = [on, jitter, dup, gap, on[:1], on[:0], on[:2], np.array([t0, t0 + 3 * 10**7])]

    def run(slots, times, base, period):
        idx, facts = np.full(len(times), -9, np.int64), np.full(3, -9, np.int64)
        return np.float64(slots(times, len(times), base, period, idx, facts)), idx, facts

    for times in cases:
        times = np.ascontiguousarray(times, np.int64)
        for base, period in ((t0, 1e7), (int(times[0]) if len(times) else 0, 1e8),
                             (t0 + 5_000_000, 1e7)):
            both_tiers(align._slots, run, times, base, period)


def test_backwards_tiers_agree() -> None:
    rng = np.random.default_rng(10)
    t = np.cumsum(rng.integers(-3, 10, 500)).astype(np.int64)

    def run(backwards, times):
        facts = np.full(2, -9, np.int64)
        backwards(times, len(times), facts)
        return (facts,)

    for times in (t, np.sort(t), t[:0], t[:1], np.array([5, 5, 4, 4, 6], np.int64)):
        both_tiers(align._backwards, run, times)


def test_value_check_tiers_agree() -> None:
    rng = np.random.default_rng(8)
    v = rng.normal(0, 30, 2000)
    v[rng.integers(0, 2000, 40)] = np.nan
    v[rng.integers(0, 2000, 20)] = np.inf
    v[rng.integers(0, 2000, 20)] = -np.inf
    v[:6] = [5e-324, -0.0, 0.0, 50.0, 10.0, -1.01325]

    def run(check, x, lo, hi, sat):
        w, facts = x.copy(), np.full(6, -9, np.int64)
        return np.float64(check(w, len(w), lo, hi, sat, facts)), w, facts

    for x in (v, v[:1], v[:0], np.full(5, np.nan), np.array([np.inf, 3.0, -np.inf])):
        for lo, hi, sat in ((-1.01325, 50.0, 10.0), (-np.inf, np.inf, np.nan),
                            (0.0, 0.0, 0.0), (-200.0, 200.0, np.nan)):
            both_tiers(align._value_facts, run, x, lo, hi, sat)


def test_power_interpolation_tiers_agree() -> None:
    rng = np.random.default_rng(9)
    g = np.arange(5000) * 0.01
    tp = np.cumsum(rng.choice([0.1, 0.1, 0.1, 0.3, 0.099, 1.0], 400)) + rng.uniform(-1, 1)
    tp[5] = tp[4] + 0.25 + 1e-9  # exactly the longest interval interpolated
    tp = np.ascontiguousarray(np.sort(tp))
    v = rng.normal(size=400)
    v[3] = np.nan

    def run(interp, m, grid):
        out, ok = np.full(len(grid), -7.0), np.zeros(len(grid), bool)
        interp(tp, m, grid, len(grid), v, 0.25 + 1e-9, out, ok)
        return out, ok

    for m in (400, 1, 2, 50):
        for grid in (g, g[:1], g[:0], g + 0.005):
            both_tiers(align._interp_short_gaps, run, m, np.ascontiguousarray(grid))


# -- filters, the valve lag, the play operator, IDIM's Gram sums, DIDIM's kernels ---------
def signal(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(0, 1, n))
    x[n // 3] = np.nan
    x[n // 2:n // 2 + 5] = 1e-310  # subnormals
    return x


def test_filter_and_lag_tiers_agree() -> None:
    x = signal(800, 1)
    for order, cut in ((2, 5.0), (4, 0.3)):
        sos = lowpass_sos(order, cut, 0.01)
        zi = sosfilt_zi(sos) * 0.7
        outs = []
        for f in (_sosfilt_inplace_py.python, compiled(_sosfilt_inplace_py)):
            y, z = x.copy(), zi.copy()
            f(sos, len(sos), y, len(y), z)
            outs.append((y, z))
        same(*[o[0] for o in outs])
        same(*[o[1] for o in outs])
    u = np.abs(x)
    u[400:] = 0.0  # the lag decays towards zero: the subnormal flush
    ok = np.isfinite(x) & (np.arange(800) % 7 != 0)
    for a, p0, delay in ((0.3, 2.0, 0), (0.05, 1e-29, 3), (1.0, 0.0, 900), (0.5, 1.0, 800)):
        ys = [np.empty(800), np.empty(800)]
        _lag_kernel.python(u, 800, a, p0, delay, ys[0])
        compiled(_lag_kernel)(u, 800, a, p0, delay, ys[1])
        same(*ys)
        same(_lag_mse_kernel.python(u, x, ok, 800, a, p0, delay),
             compiled(_lag_mse_kernel)(u, x, ok, 800, a, p0, delay))
    none = np.zeros(800, np.bool_)
    same(_lag_mse_kernel.python(u, x, none, 800, 0.3, 0.0, 0),
         compiled(_lag_mse_kernel)(u, x, none, 800, 0.3, 0.0, 0))


def test_play_tiers_agree() -> None:
    x = signal(800, 1)
    x[700:] = [np.inf, -np.inf, np.nan, 0.0, -0.0, 1e-310, -1e-310] * 14 + [5.0, 5.0]
    k = energy_air._play_kernel
    for w in (0.0, 0.05, 2.0, 1e-310, np.inf, np.nan):
        for n in (800, 699, 1, 0):  # whole, cut, one sample, empty
            ys = [np.full(800, 7.0), np.full(800, 7.0)]
            k.python(x, n, w, ys[0])
            compiled(k)(x, n, w, ys[1])
            same(*ys)
    same(energy_air._play(x[:0], 0.1), np.zeros(0))


def test_gram_tiers_agree() -> None:
    rng = np.random.default_rng(3)
    C = rng.normal(0, 1, (500, 12))
    C[rng.random((500, 12)) < 0.2] = 0.0
    C[10, 3] = 0.0
    C[10, 5] = np.inf  # skipped where its row partner is zero, in both tiers
    C[20:40, 7] = 1e-300  # products underflow to zero and minus zero
    C[20:40, 8] = -1e-300
    idx = np.sort(rng.choice(500, 300, replace=False)).astype(np.int64)
    for blk in (1, 7, 80, 1000):
        _, block = np.unique(idx // blk, return_inverse=True)
        block = block.astype(np.int64)
        nb = int(block.max()) + 1
        for n in (300, 137):  # every row, the first ones
            a, b = np.zeros((nb, 12, 12)), np.zeros((nb, 12, 12))
            idim._gram_kernel.python(C, 12, idx, n, block, a)
            compiled(idim._gram_kernel)(C, 12, idx, n, block, b)
            same(a, b)
    for C2 in (np.full((3, 12), np.nan), np.zeros((3, 12))):  # NaN rows, all-zero rows
        a, b = np.zeros((1, 12, 12)), np.zeros((1, 12, 12))
        rows = np.arange(3, dtype=np.int64)
        idim._gram_kernel.python(C2, 12, rows, 3, rows * 0, a)
        compiled(idim._gram_kernel)(C2, 12, rows, 3, rows * 0, b)
        same(a, b)
    empty = np.zeros((0, 12, 12))
    idim._gram_kernel.python(C, 12, idx[:0], 0, idx[:0], empty)
    compiled(idim._gram_kernel)(C, 12, idx[:0], 0, idx[:0], empty)


def test_didim_start_pressure_tiers_agree() -> None:
    # Segments near each other (the warm-up runs on from the last start), far apart
    # (restarted from the measurement), at the log's start, and a NaN measurement.
    pc = np.abs(signal(3000, 5))
    pc[np.isnan(pc)] = 0.5
    pm = signal(3000, 6)
    pm[1480:1500] = np.nan
    starts = np.array([0, 3, 40, 80, 120, 1500, 1540, 2900], np.int64)
    kernel = didim._start_pressure_kernel
    for e, warm in ((0.8, 50), (0.0, 2), (0.999, 10)):
        for n in (0, 5, len(starts)):
            a, b = np.full(len(starts), 9.0), np.full(len(starts), 9.0)
            da, db = np.full(len(starts), 9.0), np.full(len(starts), 9.0)
            kernel.python(pc, pm, e, 0.3, starts, n, warm, a, da)
            compiled(kernel)(pc, pm, e, 0.3, starts, n, warm, b, db)
            same(a, b)
            same(da, db)
        # The pressures do not depend on whether the derivative is asked for.
        kernel.python(pc, pm, e, 0.0, starts, len(starts), warm, b, db)
        same(a, b)
    # A NaN measurement where a warm-up starts is replaced by the command; a NaN
    # command runs through.
    pm[0], pc[2950] = np.nan, np.nan
    a, b, da, db = (np.empty(len(starts)) for _ in range(4))
    kernel.python(pc, pm, 0.5, 0.1, starts, len(starts), 10, a, da)
    compiled(kernel)(pc, pm, 0.5, 0.1, starts, len(starts), 10, b, db)
    same(a, b)
    same(da, db)


def segments_case(nd_codes: list[int], model: str, seed: int) -> dict:
    """A small DIDIM segments job: a random drive, gate crossings, start states."""
    from exolog.dynamics import params as P
    from exolog.dynamics.params import ModelParams

    rng = np.random.default_rng(seed)
    n = 120
    pv = ModelParams(pressure_time_constant_s=0.04, coulomb_friction_Nm=0.3,
                     torque_offset_Nm=0.1, muscle_model=model, muscle_beta=0.2,
                     muscle_contraction_per_rad=0.15, muscle_precontraction=0.05).as_vector()
    cross = np.full(n, -1.0)
    cross[rng.choice(n, 15, replace=False)] = rng.random(15)
    cross[7] = 0.0  # a crossing at the very start of a tick
    starts = np.array([0, 30, 31, 80], np.int64)
    codes = np.array(nd_codes, np.int64)
    ns, nd, L = len(starts), len(codes), 30
    x0 = np.column_stack([rng.normal(0.3, 0.4, ns), rng.normal(0, 1, ns),
                          rng.uniform(0, 3, ns), rng.uniform(0, 3, ns)])
    x0[2, 1] = 1e-310  # a subnormal speed
    return dict(pv=pv, starts=starts, seg_len=L, x0=x0,
                dx0=rng.normal(size=(ns, 4, nd)), gate_start=(rng.random(n) < 0.5) * 1.0,
                cross_frac=cross, pc1=rng.uniform(0, 4, n), pc2=rng.uniform(0, 4, n),
                u3=rng.normal(0, 2, n), nsub=1, smooth=0.01, codes=codes,
                scales=np.where(codes == P.TAUG, -1.0, 1.0) * 1.0)


def same_but_nan_signs(a, b) -> None:
    """:func:`same`, except that a NaN's sign and payload may differ.

    Where two NaNs of different signs meet (an input's NaN, and libm's or an invalid
    operation's, which is negative on x86), IEEE 754 leaves the result's unspecified
    and compilers commute ``a + b``: numpy's scalar arithmetic (the Python tier) and
    the C compiler do not pick the same operand.
    """
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    nan = np.isnan(a)
    assert (nan == np.isnan(b)).all()
    assert a[~nan].tobytes() == b[~nan].tobytes()


def segments_both(case: dict, compare=same) -> None:
    """Both tiers of the segments kernel on one job (scratch and outputs prefilled)."""
    from exolog.analysis.identify import sensitivity

    c = dict(case)
    ns, nd, L1 = len(c["starts"]), len(c["codes"]), c["seg_len"] + 1
    outs = []
    for f in (sensitivity._segments_tangent.python, compiled(sensitivity._segments_tangent)):
        o = [np.full((ns, L1), 7.0), np.full((ns, L1, 2), 7.0), np.full((ns, L1, nd), 7.0),
             np.full((ns, L1, 2, nd), 7.0)]
        f(c["pv"], c["starts"], ns, c["seg_len"], c["x0"], c["dx0"], c["gate_start"],
          c["cross_frac"], c["pc1"], c["pc2"], c["u3"], c["nsub"], c["smooth"], c["codes"], nd,
          c["scales"], *o, np.full(2 * c["nsub"] + 1 + 14 * nd, 7.0))
        outs.append(o)
    for a, b in zip(*outs):
        compare(a, b)


@pytest.mark.parametrize("model", ["linear", "mckibben"])
def test_segments_kernel_tiers_agree(model: str) -> None:
    from exolog.analysis.identify.sensitivity import PV_INDEX
    from exolog.dynamics import params as P

    every = sorted(set(PV_INDEX.values())) + [P.L1]  # L1: no derivative (zeros)
    segments_both(segments_case(every, model, 1))
    segments_both(segments_case([], model, 2))  # the residual's call: no directions
    case = segments_case([P.TAUP, P.J], model, 3)
    segments_both({**case, "nsub": 3})  # several steps a tick, crossings inside them
    segments_both({**case, "pv": np.where(np.arange(P.N_PARAMS) == P.TAUP, 0.0, case["pv"])})
    bad = {**case, "x0": case["x0"].copy(), "pc1": case["pc1"].copy(), "u3": case["u3"].copy()}
    bad["x0"][1, 1] = np.nan
    bad["pc1"][85] = np.nan
    bad["u3"][100] = -1e-310
    segments_both(bad, same_but_nan_signs)
    bad["x0"][0, 0] = np.inf  # an infinite angle: sin and cos NaN (Python's math raises)
    segments_both(bad, same_but_nan_signs)
    segments_both({**case, "starts": case["starts"][:0], "x0": case["x0"][:0],
                   "dx0": case["dx0"][:0]})  # no segment
    segments_both({**case, "seg_len": 0})


# -- the simulator: the plant (plant.h), the controllers and the loops (simulate.c) --------
def test_plant_h_takes_the_layout_of_params_h_and_the_plant_s_constant() -> None:
    """plant.h indexes by params.h (checked against params.py by test_native_params)
    and defines no position of its own; its friction width is the plant's."""
    text = (Path(_native.__file__).parent / "plant.h").read_text()
    assert '#include "params.h"' in text
    defines = dict(re.findall(r"^#define (\w+) (\S+)\s*$", text, re.M))
    assert not [k for k in defines if k.startswith("P_")]
    assert float(defines["PLANT_COULOMB_SMOOTH_RAD_S"]) == plant.COULOMB_SMOOTH_RAD_S


#: Plants for the loops: the paper's (instant valves), a lagging one with a dead time,
#: McKibben muscles with friction and offset, and one without a motor.
_PLANTS = {
    "linear": ModelParams(),
    "lag": ModelParams(pressure_time_constant_s=0.03, valve_dead_time_s=0.02),
    "mckibben": ModelParams(pressure_time_constant_s=0.03, muscle_model="mckibben",
                            muscle_beta=0.3, muscle_contraction_per_rad=0.12,
                            muscle_precontraction=0.02, valve_dead_time_s=0.03,
                            torque_offset_Nm=0.5, coulomb_friction_Nm=0.2),
    "no-motor": ModelParams(motor_gain=0.0, muscle2_gain_N_per_bar=0.0),
}


def _reference(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A wandering reference with a NaN angle and subnormal velocities."""
    rng = np.random.default_rng(seed)
    th = np.radians(20.0) + np.abs(np.cumsum(rng.normal(0, 0.02, n)))
    om = np.gradient(th, 0.01) if n > 1 else np.zeros(n)
    om[n // 2:n // 2 + 4] = 1e-310
    th[n // 3:n // 3 + 1] = np.nan
    return th, om


def closed_both(p, cmodel, controller, settings, n, substeps, sensors, horizon, u_add,
                seed=3, price=1.0, deadband_N=0.0):
    """The closed loop's two tiers on one job; every output and every buffer compared."""
    cid = simulate.CONTROLLER_ID[controller]
    cp = controllers.controller_params(controller if cid else "pdg", settings)
    cv = controllers.controller_vector(controller if cid else "pdg", cp, cmodel, price,
                                       deadband_N)
    th, om = _reference(n, seed)
    rng = np.random.default_rng(seed)
    noise = rng.normal(0, sensors.pressure_noise_bar, (n, 2)) if sensors.pressure_noise_bar \
        else np.zeros((n, 2))
    runs = []
    for run in (simulate._closed_loop_kernel.python, compiled(simulate._closed_loop_kernel)):
        x = np.array([th[0] if n else 0.3, 0.1, 0.5, 0.0])
        line, line_c = plant.delay_line(p, (0.5, 0.0)), plant.delay_line(cmodel, (0.5, 0.0))
        outs = [np.full(n, 7.0) for _ in range(4)] + [np.full((n, 2), 7.0) for _ in range(2)] \
            + [np.full((n, 3), 7.0) for _ in range(2)]
        with np.errstate(all="ignore"):
            run(p.as_vector(), cmodel.as_vector(), cid, cv, th, om, n, u_add, x, line,
                len(line), line_c, len(line_c), substeps, horizon,
                float(sensors.encoder_step_rad), noise, float(sensors.pressure_step_bar),
                float(sensors.observer_alpha), float(sensors.observer_beta), *outs)
        runs.append([x, line, line_c, *outs])
    for a, b in zip(*runs):
        same_but_nan_signs(a, b)
    return runs[0]


@pytest.mark.parametrize("plant_name", list(_PLANTS))
@pytest.mark.parametrize("controller, settings", [
    ("suboptimal-paper", None), ("suboptimal", None), ("pdg", None),
    ("pdg", {"allocation": "paper"}), ("recorded", None)])
def test_closed_loop_tiers_agree(plant_name: str, controller: str, settings) -> None:
    p = _PLANTS[plant_name]
    n = 240
    rng = np.random.default_rng(1)
    u_add = rng.normal(0, 2, (n, 3)) * (rng.random((n, 3)) < 0.3)
    u_add[50:60] = -0.0
    u_add[60:70] = 1e-310
    noisy = simulate.SensorModel()
    # The plant and the controller's model apart (the device's nominal model), noisy
    # sensors, RK4 substeps, a short horizon (its terminal weights every 7 ticks).
    out = closed_both(p, controllers.nominal_model(p), controller, settings, n, 3, noisy, 7,
                      u_add)
    assert np.isfinite(out[3][:n // 3]).all()  # real numbers compared, up to the NaN
    # The controller on the plant itself, ideal sensors, the paper's discrete model.
    closed_both(p, p, controller, settings, n, 0, simulate.IDEAL_SENSORS, n, np.zeros((n, 3)))
    # An observer on exact angles (no encoder): the plant's steps, alpha below 1.
    closed_both(p, p, controller, settings, 50, 0,
                simulate.SensorModel(encoder_counts_per_rev=0, pressure_bits=0), 0,
                np.zeros((50, 3)))


@pytest.mark.parametrize("controller, settings", [
    ("suboptimal", {"r_muscle_rise": 3.0, "r_muscle1": 0.3}), ("suboptimal", None),
    ("pdg", None), ("suboptimal-paper", None)])
def test_closed_loop_tiers_agree_with_a_dead_band_and_a_rise_weight(controller, settings):
    # The valves' dead band (every law) and the rise weight read the held commands.
    p = _PLANTS["mckibben"]
    n = 240
    rng = np.random.default_rng(2)
    u_add = rng.normal(0, 5, (n, 3)) * (rng.random((n, 3)) < 0.3)
    out = closed_both(p, controllers.nominal_model(p), controller, settings, n, 3,
                      simulate.SensorModel(), 7, u_add, price=7.0, deadband_N=12.0)
    assert np.isfinite(out[3][:n // 3]).all()


def test_closed_loop_tiers_agree_on_an_empty_run() -> None:
    p = _PLANTS["lag"]
    closed_both(p, p, "suboptimal", None, 0, 2, simulate.SensorModel(), 0, np.zeros((0, 3)))


def open_both(p, inputs, pressure_given, x_start, every, substeps, gates):
    """The open loop's two tiers on one job; every output and every buffer compared."""
    n = len(inputs)
    runs = []
    for run in (simulate._open_loop_kernel.python, compiled(simulate._open_loop_kernel)):
        x = np.full(4, 7.0)
        line = plant.delay_line(p, (0.0, 0.0))
        outs = [np.full(n, 7.0), np.full(n, 7.0), np.full((n, 2), 7.0), np.full((n, 3), 7.0)]
        with np.errstate(all="ignore"):
            run(p.as_vector(), inputs, n, pressure_given, x_start, every, substeps, gates, x,
                line, len(line), *outs)
        runs.append([x, line, *outs])
    for a, b in zip(*runs):
        same_but_nan_signs(a, b)


@pytest.mark.parametrize("plant_name", list(_PLANTS))
@pytest.mark.parametrize("pressure_given", [0, 1])
def test_open_loop_tiers_agree(plant_name: str, pressure_given: int) -> None:
    p = _PLANTS[plant_name]
    n = 300
    rng = np.random.default_rng(9)
    if pressure_given:  # measured pressures (bar), some below zero, NaN and subnormal
        inputs = np.column_stack([rng.uniform(-0.2, 4, n), rng.uniform(-0.2, 4, n),
                                  rng.normal(0, 3, n)])
    else:  # force commands (N), beyond the supply and below zero
        inputs = np.column_stack([rng.uniform(-300, 4000, n), rng.uniform(-300, 4000, n),
                                  rng.normal(0, 40, n)])
    inputs[17] = np.nan
    inputs[40:45, :2] = -0.0
    inputs[45:50, 2] = 1e-310
    x_start = np.column_stack([rng.uniform(0.2, 1.6, n), rng.normal(0, 1, n),
                               rng.uniform(0, 4, n), rng.uniform(0, 4, n)])
    x_start[100] = np.nan  # a segment that starts from a NaN state
    gates = np.where(rng.random(n) < 0.5, np.nan, rng.uniform(0.2, 0.5, n))
    for every, substeps in ((0, 0), (7, 0), (25, 2), (1, 1)):
        open_both(p, inputs, pressure_given, x_start, every, substeps, gates)
        open_both(p, inputs, pressure_given, x_start, every, substeps, np.full(n, np.nan))
    open_both(p, inputs[:0], pressure_given, x_start[:0], 0, 0, gates[:0])


def test_controller_and_bounded_step_tiers_agree() -> None:
    rng = np.random.default_rng(4)
    inf = np.full(3, np.inf)
    for _ in range(400):
        a = rng.normal(0, 1, 3) * (rng.random(3) < 0.8)
        r = rng.uniform(1e-6, 3.0, 3)
        lo = np.array([0.0, 0.0, -rng.uniform(0.1, 2)])
        hi = np.array([rng.uniform(0.1, 2), rng.uniform(0.1, 2), -lo[2]])
        c, q22 = rng.normal(0, 3), rng.uniform(0, 20)
        for args in ((c, q22, a, r, lo, hi), (c, q22, a, r, -inf, inf), (np.nan, q22, a, r, lo, hi),
                     (c, q22, np.zeros(3), r, lo, hi), (1e-310, q22, a, r, lo, -lo)):
            u1, u2 = np.full(3, 7.0), np.full(3, 7.0)
            with np.errstate(all="ignore"):
                controllers.solve_bounded_step.python(*args, u1)
                compiled(controllers.solve_bounded_step)(*args, u2)
            same_but_nan_signs(u1, u2)
    for name in ("linear", "mckibben", "no-motor"):
        p = _PLANTS[name]
        pv = p.as_vector()
        for controller, settings in (("suboptimal-paper", None), ("suboptimal", None),
                                     ("suboptimal", {"r_muscle_rise": 2.0}),
                                     ("suboptimal", {"weights": "absolute"}),
                                     ("pdg", None), ("pdg", {"allocation": "paper"})):
            cv = controllers.controller_vector(
                controller, controllers.controller_params(controller, settings), p, 3.0)
            for theta in (0.1, p.theta0_rad, 0.9, np.nan, -0.0, 1e-310):
                for omega in (0.0, -0.0, 2.0, np.nan):
                    for terminal in (0, 1):
                        u1, u2 = np.full(3, 7.0), np.full(3, 7.0)
                        args = (simulate.CONTROLLER_ID[controller], cv, pv, theta, omega,
                                0.5, -0.3, 0.52, -0.1, terminal)
                        with np.errstate(all="ignore"):
                            controllers.controller_step.python(*args, u1)
                            compiled(controllers.controller_step)(*args, u2)
                        same_but_nan_signs(u1, u2)
