/* allocwhere: a test-only companion of alloccount.c (same hook, same build line) that says
   *which step* of a loop made an allocator call and *where* it came from, without making
   an object while it records:

     start(n)  the window opens: n step slots and a record per call, preallocated here
     mark(x)   a step ends: its slot gets the calls so far (raw+mem+obj), CLOCK_MONOTONIC
               and the float x (the caller's: e.g. frames received so far); returns None
     stop()    the window closes
     counts()  (raw, mem, obj, 0, 0) as alloccount's counts()
     steps()   [(calls, monotonic_ns, x, floats_free, blocks), ...] per mark (after the
               window; the float free list's length then, pymalloc's blocks in use)
     calls()   [(mark_index, domain, size, thread_is_main, python_frames, c_frames,
                 floats_free, address), ...]
               each call in the window: the Python frames (file, function, line) innermost
               first, and the C return addresses resolved with dladdr (symbol+offset)

   Build as alloccount.c (cc -shared -fPIC -O2 -I<python include> -I<numpy include>);
   tests/test_raw_loop_alloc.py and the SocketCAN tier build it. Python 3.11 (the frame
   walk reads the interpreter's own frames, pycore_frame.h). Not the project's shared
   tool: the tests' assertions use alloccount.c. */
#define PY_SSIZE_T_CLEAN
#define _GNU_SOURCE
#include <Python.h>
#define Py_BUILD_CORE 1
#include "internal/pycore_frame.h"
#include "internal/pycore_interp.h"
#undef Py_BUILD_CORE
#include <dlfcn.h>
#include <execinfo.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define PYFRAMES 4
#define CFRAMES 12
typedef struct {
    unsigned long long mark; int dom; size_t size; int main_thread; int floats_free; void *ptr;
    PyCodeObject *code[PYFRAMES]; int lasti[PYFRAMES];
    void *c[CFRAMES]; int nc;
} Rec;
typedef struct { unsigned long long calls; long long ns; double x; int floats_free; Py_ssize_t blocks; } Slot;

static unsigned long long cnt[3];
static PyMemAllocatorEx orig[3];
static int installed = 0, active = 0, inside = 0;
static Slot *slots = NULL; static size_t nslots = 0, cap_slots = 0;
static Rec *recs = NULL; static size_t nrecs = 0, cap_recs = 0, lost = 0;
static pthread_t main_thread;

static void record(int d, size_t n) {
    if (!active || inside) return;
    if (nrecs >= cap_recs) { lost++; return; }
    inside = 1;
    Rec *r = &recs[nrecs++];
    r->mark = nslots; r->dom = d; r->size = n;
    r->main_thread = pthread_equal(pthread_self(), main_thread);
    PyThreadState *ts = PyGILState_GetThisThreadState();
    r->floats_free = ts ? ts->interp->float_state.numfree : -1;
    _PyInterpreterFrame *f = (ts && ts->cframe) ? ts->cframe->current_frame : NULL;
    for (int i = 0; i < PYFRAMES; i++) {
        if (f) { r->code[i] = f->f_code; Py_INCREF(f->f_code);
                 r->lasti[i] = _PyInterpreterFrame_LASTI(f); f = f->previous; }
        else { r->code[i] = NULL; r->lasti[i] = -1; }
    }
    r->nc = backtrace(r->c, CFRAMES);
    inside = 0;
}

#define DOMIDX(ctx) ((int)(intptr_t)(ctx))
static void *kept(void *p) { if (active && !inside && nrecs && nrecs <= cap_recs) recs[nrecs - 1].ptr = p; return p; }
static void *w_malloc(void *ctx, size_t n) { int d = DOMIDX(ctx); cnt[d]++; record(d, n); return kept(orig[d].malloc(orig[d].ctx, n)); }
static void *w_calloc(void *ctx, size_t a, size_t b) { int d = DOMIDX(ctx); cnt[d]++; record(d, a * b); return kept(orig[d].calloc(orig[d].ctx, a, b)); }
static void *w_realloc(void *ctx, void *p, size_t n) { int d = DOMIDX(ctx); cnt[d]++; record(d, n); return kept(orig[d].realloc(orig[d].ctx, p, n)); }
static void w_free(void *ctx, void *p) { int d = DOMIDX(ctx); orig[d].free(orig[d].ctx, p); }

static PyObject *install(PyObject *self, PyObject *args) {
    if (!installed) {
        void *prime[2];
        backtrace(prime, 2);  /* its first call loads the unwinder (allocates): not in a window */
        main_thread = pthread_self();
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
static PyObject *start(PyObject *self, PyObject *arg) {
    Py_ssize_t n = PyLong_AsSsize_t(arg);
    if (n < 1) { if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "n >= 1"); return NULL; }
    active = 0;
    free(slots); free(recs);
    slots = calloc((size_t)n, sizeof(Slot)); cap_slots = (size_t)n; nslots = 0;
    cap_recs = 4096; recs = calloc(cap_recs, sizeof(Rec)); nrecs = 0; lost = 0;
    if (!slots || !recs) return PyErr_NoMemory();
    active = 1;
    Py_RETURN_NONE;
}
static PyObject *mark(PyObject *self, PyObject *x) {
    if (active && nslots < cap_slots) {
        struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);
        Slot *s = &slots[nslots++];
        s->calls = cnt[0] + cnt[1] + cnt[2];
        s->ns = (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
        s->x = PyFloat_Check(x) ? PyFloat_AS_DOUBLE(x) : -1.0;
        PyThreadState *ts = PyGILState_GetThisThreadState();
        s->floats_free = ts ? ts->interp->float_state.numfree : -1;
        s->blocks = _Py_GetAllocatedBlocks();
    }
    Py_RETURN_NONE;
}
static PyObject *stop(PyObject *self, PyObject *args) { active = 0; Py_RETURN_NONE; }
static PyObject *steps(PyObject *self, PyObject *args) {
    PyObject *out = PyList_New(0);
    for (size_t i = 0; out && i < nslots; i++) {
        PyObject *t = Py_BuildValue("(KLdin)", slots[i].calls, slots[i].ns, slots[i].x, slots[i].floats_free, slots[i].blocks);
        if (!t || PyList_Append(out, t) < 0) { Py_XDECREF(t); Py_DECREF(out); return NULL; }
        Py_DECREF(t);
    }
    return out;
}
static PyObject *calls(PyObject *self, PyObject *args) {
    PyObject *out = PyList_New(0);
    for (size_t i = 0; out && i < nrecs; i++) {
        Rec *r = &recs[i];
        PyObject *py = PyList_New(0), *c = PyList_New(0);
        for (int k = 0; k < PYFRAMES && r->code[k]; k++) {
            PyCodeObject *co = r->code[k];
            int line = PyCode_Addr2Line(co, r->lasti[k] * (int)sizeof(_Py_CODEUNIT));
            PyObject *t = Py_BuildValue("(OOi)", co->co_filename, co->co_name, line);
            PyList_Append(py, t); Py_DECREF(t);
        }
        for (int k = 0; k < r->nc; k++) {
            Dl_info info; char buf[256];
            if (dladdr(r->c[k], &info) && info.dli_sname)
                snprintf(buf, sizeof buf, "%s+0x%lx", info.dli_sname,
                         (unsigned long)((char *)r->c[k] - (char *)info.dli_saddr));
            else if (dladdr(r->c[k], &info) && info.dli_fname)
                snprintf(buf, sizeof buf, "%s+0x%lx", strrchr(info.dli_fname, '/') ? strrchr(info.dli_fname, '/') + 1 : info.dli_fname,
                         (unsigned long)((char *)r->c[k] - (char *)info.dli_fbase));
            else snprintf(buf, sizeof buf, "%p", r->c[k]);
            PyObject *s = PyUnicode_FromString(buf);
            PyList_Append(c, s); Py_DECREF(s);
        }
        PyObject *t = Py_BuildValue("(KinNNNiK)", r->mark, r->dom, (Py_ssize_t)r->size,
                                    PyBool_FromLong(r->main_thread), py, c, r->floats_free,
                                    (unsigned long long)(uintptr_t)r->ptr);
        if (!t || PyList_Append(out, t) < 0) { Py_XDECREF(t); Py_DECREF(out); return NULL; }
        Py_DECREF(t);
    }
    return out;
}
static PyObject *counts(PyObject *self, PyObject *args) {
    return Py_BuildValue("(KKKKK)", cnt[0], cnt[1], cnt[2], 0ULL, 0ULL);
}
static PyObject *lost_calls(PyObject *self, PyObject *args) { return PyLong_FromSize_t(lost); }
static PyMethodDef methods[] = {
    {"install", install, METH_NOARGS, ""},
    {"counts", counts, METH_NOARGS, ""},
    {"start", start, METH_O, ""},
    {"mark", mark, METH_O, ""},
    {"stop", stop, METH_NOARGS, ""},
    {"steps", steps, METH_NOARGS, ""},
    {"calls", calls, METH_NOARGS, ""},
    {"lost", lost_calls, METH_NOARGS, ""},
    {NULL, NULL, 0, NULL}};
static struct PyModuleDef mod = {PyModuleDef_HEAD_INIT, "allocwhere", NULL, -1, methods};
PyMODINIT_FUNC PyInit_allocwhere(void) { return PyModule_Create(&mod); }
