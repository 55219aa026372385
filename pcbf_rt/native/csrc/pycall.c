/* The native filter call as a CPython builtin: argument copies, the step and the record's
 * snapshot in one call from Python (pcbf_rt/native/pycall.py builds and binds it).
 *
 * A bound call is a builtin function whose self is a capsule of the filter's pointers. Called
 * as call(x, u_ref, t, w) it
 *  - copies x, u_ref and w into the step's input vector when each is a C-contiguous 1-D
 *    float64 buffer of the right length (w: None when the model has none), and t;
 *    otherwise it does nothing and returns None (Python then checks and copies them);
 *  - calls the runtime's step (Python's entry, step.c's step_py);
 *  - on STEP_DONE copies the snapshot (the filter's bound `copy` method), then takes the step
 *    (k <- k+) and returns the copy; any other outcome is returned as an int, the step not
 *    taken, for Python's rare paths.
 * The GIL is held throughout, as with the ctypes call it replaces.
 */
#undef _POSIX_C_SOURCE
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

#ifndef PCBF_PY_MODULE /* the module's name and its digest function's (prefixed per build) */
#define PCBF_PY_MODULE pcbf_pycall
#define PCBF_PY_DIGEST pcbf_pycall_digest
#endif
#define PCBF_PY_STR2(a) #a
#define PCBF_PY_STR(a) PCBF_PY_STR2(a)
#define PCBF_PY_CAT2(a, b) a##b
#define PCBF_PY_CAT(a, b) PCBF_PY_CAT2(a, b)

typedef int (*pcbf_py_step_fn)(void *);

typedef struct {
    pcbf_py_step_fn step;
    void *handle;
    double *x, *uref, *w, *t, *k, *knext;
    Py_ssize_t nx, nu, nw, nk;
    PyObject *copy; /* the snapshot's bound copy method (a strong reference) */
} pcbf_py_call;

static const char *CAPSULE = "pcbf_rt.native.pycall";

/* Copy a C-contiguous 1-D float64 buffer of n items into dst; 0 (nothing written) if obj is
 * not one. */
static int copy_in(PyObject *obj, double *dst, Py_ssize_t n) {
    Py_buffer b;
    int ok;
    if (PyObject_GetBuffer(obj, &b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
        PyErr_Clear();
        return 0;
    }
    ok = b.ndim == 1 && b.shape[0] == n && b.itemsize == (Py_ssize_t)sizeof(double) &&
         b.format != NULL && strcmp(b.format, "d") == 0;
    if (ok) memcpy(dst, b.buf, (size_t)n * sizeof(double));
    PyBuffer_Release(&b);
    return ok;
}

static PyObject *call(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    pcbf_py_call *c = (pcbf_py_call *)PyCapsule_GetPointer(self, CAPSULE);
    PyObject *w, *data;
    double t;
    int code;
    if (c == NULL) return NULL;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "call(x, u_ref, t, w) takes 4 arguments");
        return NULL;
    }
    w = args[3];
    if (!PyFloat_CheckExact(args[2]) || !copy_in(args[0], c->x, c->nx) ||
        !copy_in(args[1], c->uref, c->nu))
        Py_RETURN_NONE;
    if (c->nw ? !copy_in(w, c->w, c->nw) : w != Py_None) Py_RETURN_NONE;
    t = PyFloat_AS_DOUBLE(args[2]);
    *c->t = t;
    code = c->step(c->handle);
    if (code != 0) return PyLong_FromLong(code);
    data = PyObject_CallNoArgs(c->copy);
    if (data == NULL) return NULL;
    memcpy(c->k, c->knext, (size_t)c->nk * sizeof(double));
    return data;
}

static PyMethodDef CALL_DEF = {"native_call", (PyCFunction)(void (*)(void))call, METH_FASTCALL,
                               "call(x, u_ref, t, w): the native filter call (module doc)"};

static void release(PyObject *capsule) {
    pcbf_py_call *c = (pcbf_py_call *)PyCapsule_GetPointer(capsule, CAPSULE);
    if (c == NULL) return;
    Py_XDECREF(c->copy);
    PyMem_Free(c);
}

/* bind(step, handle, x, nx, u_ref, nu, w, nw, t, k, k_next, nk, copy): the bound call. The
 * pointers are addresses (ints) of buffers the caller keeps alive with the call. */
static PyObject *bind(PyObject *module, PyObject *args) {
    unsigned long long step, handle, x, uref, w, t, k, knext;
    Py_ssize_t nx, nu, nw, nk;
    PyObject *copy, *capsule, *fn;
    pcbf_py_call *c;
    (void)module;
    if (!PyArg_ParseTuple(args, "KKKnKnKnKKKnO", &step, &handle, &x, &nx, &uref, &nu, &w, &nw,
                          &t, &k, &knext, &nk, &copy))
        return NULL;
    if (!PyCallable_Check(copy)) {
        PyErr_SetString(PyExc_TypeError, "copy must be callable");
        return NULL;
    }
    c = (pcbf_py_call *)PyMem_Malloc(sizeof(pcbf_py_call));
    if (c == NULL) return PyErr_NoMemory();
    c->step = (pcbf_py_step_fn)(uintptr_t)step;
    c->handle = (void *)(uintptr_t)handle;
    c->x = (double *)(uintptr_t)x;
    c->uref = (double *)(uintptr_t)uref;
    c->w = (double *)(uintptr_t)w;
    c->t = (double *)(uintptr_t)t;
    c->k = (double *)(uintptr_t)k;
    c->knext = (double *)(uintptr_t)knext;
    c->nx = nx;
    c->nu = nu;
    c->nw = nw;
    c->nk = nk;
    Py_INCREF(copy);
    c->copy = copy;
    capsule = PyCapsule_New(c, CAPSULE, release);
    if (capsule == NULL) {
        Py_DECREF(copy);
        PyMem_Free(c);
        return NULL;
    }
    fn = PyCFunction_New(&CALL_DEF, capsule);
    Py_DECREF(capsule);
    return fn;
}

static PyMethodDef METHODS[] = {
    {"bind", bind, METH_VARARGS, "bind(...): a filter's native call (module doc)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef MODULE = {PyModuleDef_HEAD_INIT, PCBF_PY_STR(PCBF_PY_MODULE),
                                    "pcbf_rt's native filter call", -1, METHODS,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PCBF_PY_CAT(PyInit_, PCBF_PY_MODULE)(void) { return PyModule_Create(&MODULE); }

/* The cache entry's name, for pcbf_rt/native/build.py's check before the module loads. */
__attribute__((visibility("default"))) const char *PCBF_PY_DIGEST(void) { return PCBF_DIGEST; }
