/* The library's identity: the digest of the sources it was built from, and an
 * (empty) Python module so that the built file is also a valid extension module. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "exolog_native.h"

#ifndef EXOLOG_NATIVE_DIGEST
#define EXOLOG_NATIVE_DIGEST "unknown"
#endif

EXO_API const char *exo_sources_digest(void) { return EXOLOG_NATIVE_DIGEST; }

static struct PyModuleDef lib_module = {
    PyModuleDef_HEAD_INIT, "_lib",
    "exolog's compiled kernels; loaded with ctypes by exolog._native, not imported.", -1,
    NULL, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__lib(void) { return PyModule_Create(&lib_module); }
