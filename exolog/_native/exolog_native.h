/* exolog's compiled kernels: shared conventions.
 *
 * Each kernel is the C twin of a Python function of the same name (its "Python
 * tier"), doing the same floating-point operations in the same order, so the two
 * give the same results bit for bit (tests/test_tiers.py). The library is built at
 * install time (setup.py) with -ffp-contract=off: no fused multiply-add, whatever
 * the target, because a fused a*b+c rounds once where Python rounds twice.
 *
 * Arrays arrive as pointers to C-contiguous data (the loader checks dtype and
 * layout), lengths as int64_t; outputs are arrays the caller allocated.
 */
#ifndef EXOLOG_NATIVE_H
#define EXOLOG_NATIVE_H

#include <math.h>
#include <stdint.h>
#include <string.h>

#if defined(_WIN32)
#define EXO_API __declspec(dllexport)
#else
#define EXO_API __attribute__((visibility("default")))
#endif

#endif
