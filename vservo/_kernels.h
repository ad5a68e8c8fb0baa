/* What every kernel of the extension vservo._kernels shares: its size limits and the
 * argument converters that check the buffers it reads and writes.
 *
 * Limits. The kernels keep their work arrays on the stack, sized by these bounds; an entry
 * point refuses (ValueError) anything larger, and the Python callers check the same bounds
 * once, when they configure, to run the numpy reference instead (vservo.kernels.fits reads
 * them from the module's LIMITS).
 *
 * Buffers. Every array argument is parsed with "O&" and one of the converters below
 * (KIN, KOUT, KINDEX), never "y*"/"w*", which take any contiguous bytes: a converter asks for
 * a C-contiguous buffer with its format and refuses (TypeError) any element type other than
 * float64 (int64 for KINDEX), so an int64 or float32 array of the right byte length is never
 * read as doubles. It returns Py_CLEANUP_SUPPORTED: when a later argument fails, Python calls
 * it again to release the buffer; after a successful parse the entry point releases every
 * buffer with RELEASE on each exit path. A Py_buffer an optional argument leaves unparsed
 * must be zero-initialized ({0}): releasing it is then a no-op.
 */
#ifndef VSERVO_KERNELS_H
#define VSERVO_KERNELS_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

#define MAXN 64   /* joints of the sphere loops (indirect, MRAC, calibrated) and point IBVS */
#define MAXP 256  /* estimated parameters: p + q of the indirect loop, d of slotine_li */
#define MAXJ 64   /* joints of the tree Slotine-Li kernel */
#define MAXD 256  /* its estimated parameters */
#define MAXM 128  /* features of classical point IBVS (2 per point) */
#define MAXS 8    /* stages of the embedded Runge-Kutta loop */

/* the element format of a buffer without its byte-order prefix (native order only) */
static inline const char *kernel_format(const Py_buffer *b) {
    const char *f = b->format == NULL ? "B" : b->format;
#if PY_LITTLE_ENDIAN
    if (f[0] == '@' || f[0] == '=' || f[0] == '<') f++;
#else
    if (f[0] == '@' || f[0] == '=' || f[0] == '>' || f[0] == '!') f++;
#endif
    return f;
}

/* obj's buffer into *view: C-contiguous, `writable` when asked, elements of 8 bytes in one
 * of the formats `formats` (NUL-separated list ended by an empty string); an empty buffer of
 * any format passes when `any_empty`. Returns Py_CLEANUP_SUPPORTED, or 0 with an exception. */
static inline int kernel_buffer(PyObject *obj, Py_buffer *view, int writable,
                                const char *formats, int any_empty, const char *what) {
    if (obj == NULL) { /* the cleanup call of a parse that failed later */
        PyBuffer_Release(view);
        return 1;
    }
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) return 0;
    const char *f = kernel_format(view);
    int ok = any_empty && view->len == 0;
    for (const char *k = formats; !ok && *k; k += strlen(k) + 1)
        ok = strcmp(f, k) == 0 && view->itemsize == 8 && view->len % 8 == 0;
    if (!ok) {
        PyErr_Format(PyExc_TypeError,
                     "vservo._kernels: expected a C-contiguous %s array, got %.100s of format "
                     "'%.20s'", what, Py_TYPE(obj)->tp_name, view->format ? view->format : "B");
        PyBuffer_Release(view);
        return 0;
    }
    return Py_CLEANUP_SUPPORTED;
}

/* "O&" converters: a float64 array read (KIN) or written (KOUT), an int64 index array
 * (KINDEX: an empty array of any type means no indices) */
static inline int kernel_in(PyObject *obj, void *view) {
    return kernel_buffer(obj, view, 0, "d\0", 0, "float64");
}
static inline int kernel_out(PyObject *obj, void *view) {
    return kernel_buffer(obj, view, 1, "d\0", 0, "writable float64");
}
static inline int kernel_index(PyObject *obj, void *view) {
    return kernel_buffer(obj, view, 0, "q\0l\0", 1, "int64");
}
#define KIN(b) kernel_in, &(b)
#define KOUT(b) kernel_out, &(b)
#define KINDEX(b) kernel_index, &(b)

/* the number of doubles (or int64) in a parsed buffer */
#define COUNT(b) ((b).len / 8)

/* release every buffer listed (pointers); a zeroed one is skipped by PyBuffer_Release */
#define RELEASE(...)                                                                        \
    do {                                                                                    \
        Py_buffer *release_[] = {__VA_ARGS__};                                              \
        for (size_t k_ = 0; k_ < sizeof release_ / sizeof release_[0]; k_++)                \
            PyBuffer_Release(release_[k_]);                                                 \
    } while (0)

#endif
