/* Copied unchanged from the project's shared tools (../shared/tools/alloccount.c), so that
   a clean checkout can build it: tests/test_alloc_calls.py compiles it. */
/* alloccount: counts every call into CPython's allocators (PyMem RAW/MEM/OBJ domains) and
   numpy's data allocator, so a test can assert that a loop makes none.
   Build (inside the project's venv):
     PY=.venv/bin/python
     gcc -shared -fPIC -O2 -I"$($PY -c 'import sysconfig;print(sysconfig.get_paths()["include"])')" \
         -I"$($PY -c 'import numpy;print(numpy.get_include())')" alloccount.c \
         -o "alloccount$($PY -c 'import sysconfig;print(sysconfig.get_config_var("EXT_SUFFIX"))')"
   Use:
     import alloccount; alloccount.install()      # once; alloccount.install_numpy() for numpy
     c0 = alloccount.counts(); loop(); c1 = alloccount.counts()
     calls = sum(b - a for a, b in zip(c0[:4], c1[:4]))   # (raw, mem, obj, numpy, libc)
   counts() itself allocates its result tuple: measure an empty loop the same way and
   subtract it. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <stdint.h>
#include <stdlib.h>

static unsigned long long cnt[3];      /* raw, mem, obj: malloc+calloc+realloc */
static PyMemAllocatorEx orig[3];
static int installed = 0;
static unsigned long long np_cnt = 0;
extern unsigned long long mc_get(int) __attribute__((weak));

#define DOMIDX(ctx) ((int)(intptr_t)(ctx))
static void *w_malloc(void *ctx, size_t n) { int d = DOMIDX(ctx); cnt[d]++; return orig[d].malloc(orig[d].ctx, n); }
static void *w_calloc(void *ctx, size_t a, size_t b) { int d = DOMIDX(ctx); cnt[d]++; return orig[d].calloc(orig[d].ctx, a, b); }
static void *w_realloc(void *ctx, void *p, size_t n) { int d = DOMIDX(ctx); cnt[d]++; return orig[d].realloc(orig[d].ctx, p, n); }
static void w_free(void *ctx, void *p) { int d = DOMIDX(ctx); orig[d].free(orig[d].ctx, p); }

static void *np_malloc(void *ctx, size_t n) { np_cnt++; return malloc(n ? n : 1); }
static void *np_calloc(void *ctx, size_t a, size_t b) { np_cnt++; return calloc(a ? a : 1, b ? b : 1); }
static void *np_realloc(void *ctx, void *p, size_t n) { np_cnt++; return realloc(p, n ? n : 1); }
static void np_free(void *ctx, void *p, size_t n) { free(p); }
static PyDataMem_Handler np_handler = {"counting_handler", 1, {NULL, np_malloc, np_calloc, np_realloc, np_free}};

static PyObject *install(PyObject *self, PyObject *args) {
    if (!installed) {
        PyMemAllocatorDomain doms[3] = {PYMEM_DOMAIN_RAW, PYMEM_DOMAIN_MEM, PYMEM_DOMAIN_OBJ};
        for (int i = 0; i < 3; i++) {
            PyMem_GetAllocator(doms[i], &orig[i]);
            PyMemAllocatorEx a = {(void *)(intptr_t)i, w_malloc, w_calloc, w_realloc, w_free};
            PyMem_SetAllocator(doms[i], &a);
        }
        installed = 1;
    }
    Py_RETURN_NONE;
}
static PyObject *install_numpy(PyObject *self, PyObject *args) {
    PyObject *cap = PyCapsule_New(&np_handler, "mem_handler", NULL);
    if (!cap) return NULL;
    PyObject *old = PyDataMem_SetHandler(cap);
    Py_DECREF(cap);
    if (!old) return NULL;
    return old;
}
/* returns (raw, mem, obj, numpy_data, libc_malloc) gross allocation-call counters */
static PyObject *counts(PyObject *self, PyObject *args) {
    unsigned long long lc = mc_get ? mc_get(0) : 0ULL;
    return Py_BuildValue("(KKKKK)", cnt[0], cnt[1], cnt[2], np_cnt, lc);
}
static PyMethodDef methods[] = {
    {"install", install, METH_NOARGS, ""},
    {"install_numpy", install_numpy, METH_NOARGS, ""},
    {"counts", counts, METH_NOARGS, ""},
    {NULL, NULL, 0, NULL}};
static struct PyModuleDef mod = {PyModuleDef_HEAD_INIT, "alloccount", NULL, -1, methods};
PyMODINIT_FUNC PyInit_alloccount(void) { import_array(); return PyModule_Create(&mod); }
