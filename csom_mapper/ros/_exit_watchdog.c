/* A process exit that needs no Python thread: csom_mapper.ros.shutdown's guard on DDS teardown.
 *
 * Fast DDS 2.14 can livelock while a participant is destroyed: its main thread spins inside
 * DomainParticipant::set_listener, holding the GIL (rclpy does not release it there), so no
 * Python thread, signal handler or timer can run again (csom_mapper/ros/shutdown.py says
 * more). This module's thread is plain C: armed before the teardown, it sleeps for the given
 * time and, unless disarmed first, writes a message to stderr and calls _exit(code).
 *
 * arm(seconds, code, message) -> None; disarm() -> None. Arming again replaces the last arm.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <errno.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static atomic_long armed_generation = 0; /* 0: disarmed; else the generation that may fire */
static atomic_long last_generation = 0;

typedef struct {
    struct timespec delay;
    int code;
    long generation;
    size_t length;
    char message[];
} Arm;

static void *watch(void *arg)
{
    Arm *arm = (Arm *)arg;
    struct timespec left = arm->delay;
    while (nanosleep(&left, &left) != 0 && errno == EINTR) {
    }
    if (atomic_load(&armed_generation) == arm->generation) {
        size_t done = 0;
        while (done < arm->length) {
            ssize_t n = write(STDERR_FILENO, arm->message + done, arm->length - done);
            if (n <= 0) {
                break;
            }
            done += (size_t)n;
        }
        _exit(arm->code);
    }
    free(arm);
    return NULL;
}

static PyObject *watchdog_arm(PyObject *self, PyObject *args)
{
    double seconds;
    int code;
    const char *message;
    Py_ssize_t length;
    (void)self;
    if (!PyArg_ParseTuple(args, "dis#", &seconds, &code, &message, &length)) {
        return NULL;
    }
    if (!(seconds > 0.0 && seconds < 86400.0)) {
        PyErr_Format(PyExc_ValueError, "seconds must be in (0, 86400), got %R",
                     PyTuple_GET_ITEM(args, 0));
        return NULL;
    }
    Arm *arm = malloc(sizeof(Arm) + (size_t)length);
    if (arm == NULL) {
        return PyErr_NoMemory();
    }
    arm->delay.tv_sec = (time_t)seconds;
    arm->delay.tv_nsec = (long)((seconds - (double)arm->delay.tv_sec) * 1e9);
    arm->code = code;
    arm->generation = atomic_fetch_add(&last_generation, 1) + 1;
    arm->length = (size_t)length;
    memcpy(arm->message, message, (size_t)length);
    atomic_store(&armed_generation, arm->generation);

    /* the thread takes no signal: SIGINT and SIGTERM stay the main thread's */
    sigset_t all, previous;
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &previous);
    pthread_t thread;
    int err = pthread_create(&thread, NULL, watch, arm);
    pthread_sigmask(SIG_SETMASK, &previous, NULL);
    if (err != 0) {
        atomic_store(&armed_generation, 0);
        free(arm);
        errno = err;
        return PyErr_SetFromErrno(PyExc_OSError);
    }
    pthread_detach(thread);
    Py_RETURN_NONE;
}

static PyObject *watchdog_disarm(PyObject *self, PyObject *unused)
{
    (void)self;
    (void)unused;
    atomic_store(&armed_generation, 0);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"arm", watchdog_arm, METH_VARARGS,
     "arm(seconds, code, message): unless disarmed within `seconds`, write `message` to stderr "
     "and _exit(code), from a C thread that needs no GIL."},
    {"disarm", watchdog_disarm, METH_NOARGS, "disarm(): the last arm does not fire."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_exit_watchdog",
    "An exit from a C thread, for a teardown that may hang holding the GIL.", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__exit_watchdog(void)
{
    return PyModule_Create(&module);
}
