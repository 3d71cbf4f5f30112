/*
 * The part of the ptczd-cosim FMU wrappers that does not depend on the FMI version.
 *
 * The FMI 2.0 wrapper (fmi2_wrapper.c) and the FMI 3.0 wrapper (fmi3_wrapper.c) include this
 * file once, after model.h and fmu_config.h, so that each binary is one translation unit whose
 * only visible symbols are the FMI functions (everything here is static). It holds the block
 * state, the evaluation of the CasADi functions, the checks of bad input, the stepping
 * (Co-Simulation), the continuous-time interface (Model Exchange), the FMU state and its
 * serialisation, directional and adjoint derivatives and logging; the wrappers translate the FMI
 * calls of their version into these functions.
 *
 * Before including it, a wrapper defines
 *   INSTANCE_CALLBACKS  the fields of Instance that hold its version's callbacks;
 * and after it, it defines the three functions declared below under "provided by the wrapper".
 *
 * Value references (both versions): inputs [0, NU), outputs [NU, NU+NY), parameters
 * [NU+NY, N_VARS), then, for a block with a continuous-time form (HAS_ME), its continuous states
 * [VR_X0, VR_X0+NXC) and their derivatives [VR_DX0, VR_DX0+NXC).
 *
 * Model Exchange is event-free: no event indicators, no time events, no discrete states; the
 * block's status check (an admissibility condition) answers Error as in Co-Simulation. The
 * continuous states are the leading NXC entries of the block state; a block whose outputs are
 * solved at the present continuous state and inputs (HAS_ME_OUTPUT: a quasi-static rod) keeps
 * the last solution in the entries after them, as the warm start of the next solve (it changes
 * no continuous state and no result beyond the solver's tolerance).
 */

#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define N_VARS (NU + NY + NP)
#define VR_OUT0 (NU)
#define VR_PAR0 (NU + NY)
#define VR_X0 (N_VARS)
#define VR_DX0 (N_VARS + NXC)
#define N_VARS_ALL (N_VARS + 2 * NXC)
/* rows [dx/dt; y] and columns [x; u] of the Model Exchange Jacobian J (applied as J s) */
#define ME_ROWS (NXC + NY)
#define ME_COLS (NXC + NU)

#define LOG_ERROR 1u /* logStatusError: always on */
#define LOG_CALLS 2u /* logCalls: traced when debug logging is on */

/* The statuses, numbered as fmi2Status and fmi3Status number them. */
typedef enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 } Status;

/* The interface an instance was created for. */
typedef enum { K_CS = 0, K_ME = 1 } Kind;

typedef enum {
    M_INSTANTIATED = 0,
    M_INIT = 1,
    M_STEP = 2,
    M_TERMINATED = 3,
    M_ERROR = 4,
    M_EVENT = 5,
    M_CONTINUOUS = 6
} Mode;

static const char *const MODE_NAMES[] = {"instantiated", "initialization mode", "step mode",
                                         "terminated", "error", "event mode",
                                         "continuous-time mode"};
#define N_MODES ((int)(sizeof MODE_NAMES / sizeof MODE_NAMES[0]))

/* A communication step within this fraction of the previous one is taken as equal to it: an
   importer whose step carries the rounding of its clock (libcosim passes h = (t + h) - t of an
   integer-nanosecond clock, off by up to an ulp of t) then gives the block the same h at every
   step, as a master with a fixed h does. A master that really changes the step changes it by
   far more. */
#define STEP_TOLERANCE 1e-6

/* Everything that makes up the FMU state (copied verbatim by get FMU state). */
typedef struct {
    double t;
    double h_step; /* the step last taken as given (0 before the first) */
    double x[NX + 1];
    double u[NU + 1];
    double p[NP + 1];
    double y[NY + 1];
    int mode;
    int y_valid;
} State;

typedef struct {
    State s;
    char *name;
    int kind;
    INSTANCE_CALLBACKS
    int logging_on;
    unsigned categories;
    const casadi_real *arg[SZ_ARG + 1];
    casadi_real *res[SZ_RES + 1];
    casadi_int iw[SZ_IW + 1];
    casadi_real w[SZ_W + 1];
    double jac[NY * NU + 1];
    double me_in[ME_COLS + 1];  /* a seed over [x; u] */
    double me_out[ME_ROWS + 1]; /* J seed over [dx/dt; y] */
    double xtmp[NX + 1];
} Instance;

/* Serialised state: this header followed by the bytes of State. */
typedef struct {
    char magic[8];
    char guid[64];
    unsigned long long size;
} StateHeader;

static const char STATE_MAGIC[8] = {'P', 'T', 'C', 'Z', 'D', 'S', 'T', '1'};

/* ------------------------------------------------------------------ provided by the wrapper */

/* Memory for the instance and its states (the importer's allocator where the version has one). */
static void *fmu_alloc(const Instance *m, size_t n, size_t size);
static void fmu_free(const Instance *m, void *ptr);
/* Hand one formatted message to the importer's logger (if there is one). */
static void fmu_emit(const Instance *m, Status status, const char *category, const char *message);

/* ------------------------------------------------------------------ helpers */

static void log_msg(const Instance *m, Status status, unsigned category, const char *fmt, ...) {
    char raw[1024];
    va_list ap;
    if (category != LOG_ERROR && !(m->logging_on && (m->categories & category))) return;
    va_start(ap, fmt);
    vsnprintf(raw, sizeof raw, fmt, ap);
    va_end(ap);
    fmu_emit(m, status, category == LOG_ERROR ? "logStatusError" : "logCalls", raw);
}

static Status fail(Instance *m, const char *fmt_prefix, const char *detail) {
    m->s.mode = M_ERROR;
    log_msg(m, ST_ERROR, LOG_ERROR, "%s%s", fmt_prefix, detail);
    return ST_ERROR;
}

/* fail() with a formatted message. */
static Status failf(Instance *m, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    return fail(m, buf, "");
}

static int all_finite(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++) {
        if (!isfinite(v[i])) return 0;
    }
    return 1;
}

static const char *var_name(unsigned vr) {
    return vr < (unsigned)N_VARS ? VAR_NAMES[vr] : (vr < (unsigned)N_VARS_ALL ? "(state)" : "?");
}

static void set_defaults(Instance *m) {
    memset(&m->s, 0, sizeof m->s);
    memcpy(m->s.u, U_START, sizeof m->s.u);
    memcpy(m->s.p, P_START, sizeof m->s.p);
    m->s.t = 0.0;
    m->s.mode = M_INSTANTIATED;
    m->s.y_valid = 0;
}

static int in_mode(const Instance *m, int a, int b, int c) {
    return m->s.mode == a || m->s.mode == b || m->s.mode == c;
}

/* ------------------------------------------------------------------ state validation */

/* The one check of an FMU state's contents. Every state that enters from outside (set FMU
   state, deserialise FMU state) and the instance's own state, before an FMI call uses it
   (REQUIRE_STATE), pass through here: the mode and the output flag in range, the time, the
   block state and a valid output cache finite, inputs and parameters finite and within their
   declared bounds (as the setters admit them). Returns 1 when valid; else 0 and *why says what
   is wrong. Reads exactly sizeof(State) bytes and indexes nothing by its contents. */
static int state_valid(const State *s, const char **why) {
    int i;
    if (s->mode < 0 || s->mode >= N_MODES) {
        *why = "the mode is out of range";
        return 0;
    }
    if (s->y_valid != 0 && s->y_valid != 1) {
        *why = "the output flag is neither 0 nor 1";
        return 0;
    }
    if (!isfinite(s->t)) {
        *why = "the time is not finite";
        return 0;
    }
    if (!(isfinite(s->h_step) && s->h_step >= 0.0)) {
        *why = "the last step size is not finite and >= 0";
        return 0;
    }
    if (!all_finite(s->x, NX)) {
        *why = "the block state is not finite";
        return 0;
    }
    for (i = 0; i < NU; i++) {
        if (!(isfinite(s->u[i]) && s->u[i] >= U_MIN[i] && s->u[i] <= U_MAX[i])) {
            *why = "an input is not finite or out of its declared range";
            return 0;
        }
    }
    for (i = 0; i < NP; i++) {
        if (!(isfinite(s->p[i]) && s->p[i] >= P_MIN[i] && s->p[i] <= P_MAX[i])) {
            *why = "a parameter is not finite or out of its declared range";
            return 0;
        }
    }
    if (s->y_valid && !all_finite(s->y, NY)) {
        *why = "the cached outputs are not finite";
        return 0;
    }
    *why = "";
    return 1;
}

static const char *mode_name(int mode) {
    return mode >= 0 && mode < N_MODES ? MODE_NAMES[mode] : "an invalid mode";
}

/* An FMI call's first check: its own state is valid (state_valid), then the call is allowed. */
#define REQUIRE_STATE(fname)                                                                   \
    do {                                                                                       \
        const char *why_;                                                                      \
        if (!state_valid(&m->s, &why_)) return failf(m, "%s: invalid FMU state: %s", fname, why_); \
    } while (0)

#define REQUIRE(cond, fname)                                                                   \
    do {                                                                                       \
        REQUIRE_STATE(fname);                                                                  \
        if (!(cond)) {                                                                         \
            return failf(m, "%s is not allowed in %s", fname, mode_name(m->s.mode));          \
        }                                                                                      \
    } while (0)

/* ------------------------------------------------------------------ model evaluation */

static int eval_init(Instance *m) {
    m->arg[0] = m->s.p;
    m->res[0] = m->xtmp;
    if (FN_INIT(m->arg, m->res, m->iw, m->w, 0)) return 1;
    if (!all_finite(m->xtmp, NX)) return 2;
    memcpy(m->s.x, m->xtmp, sizeof(double) * NX);
    return 0;
}

/* The initial state from the parameters while in initialisation mode (they may still change). */
static Status prepare(Instance *m) {
    if (m->s.mode == M_INIT && !m->s.y_valid) {
        int rc = eval_init(m);
        if (rc) return fail(m, "init(p) failed: ", rc == 2 ? "non-finite initial state" : "evaluation error");
    }
    return ST_OK;
}

static void bind_txup(Instance *m, double *t) {
    m->arg[0] = t;
    m->arg[1] = m->s.x;
    m->arg[2] = m->s.u;
    m->arg[3] = m->s.p;
}

/* The block's status code at the current (t, x, u, p): Error with its message if non-zero. */
static Status check_status(Instance *m) {
#if HAS_STATUS
    double t = m->s.t;
    double code = 0.0;
    char buf[64];
    bind_txup(m, &t);
    m->res[0] = &code;
    if (FN_STATUS(m->arg, m->res, m->iw, m->w, 0)) return fail(m, "status(): ", "evaluation error");
    if (code != 0.0) {
        int k = (int)code;
        snprintf(buf, sizeof buf, "t = %.17g s: ", t);
        if (k >= 1 && k <= N_STATUS_MESSAGES) return fail(m, buf, STATUS_MESSAGES[k - 1]);
        return fail(m, buf, "unknown status code");
    }
#endif
    (void)m;
    return ST_OK;
}

/* Model Exchange outputs solved at the present (t, x_c, u, p) (HAS_ME_OUTPUT) into y; the
   states after the continuous ones take what the solve keeps (its warm start for the next one),
   so that the status check that follows sees this solve. */
static Status me_outputs(Instance *m, double *y) {
#if HAS_ME_OUTPUT
    double t = m->s.t;
    bind_txup(m, &t);
    m->res[0] = y;
    m->res[1] = m->xtmp;
    if (FN_ME_OUTPUT(m->arg, m->res, m->iw, m->w, 0)) return fail(m, "output(): ", "evaluation error");
    if (!all_finite(m->xtmp, NX)) return fail(m, "output(): ", "the kept solution is not finite");
    memcpy(m->s.x + NXC, m->xtmp + NXC, sizeof(double) * (NX - NXC));
#else
    (void)m;
    (void)y;
#endif
    return ST_OK;
}

/* Check the status and compute the outputs at the current (t, x, u, p), once per change. */
static Status refresh(Instance *m) {
    double t = m->s.t;
    double ytmp[NY + 1];
    char buf[160];
    Status st;
    int solved = HAS_ME_OUTPUT && m->kind == K_ME;
    if (m->s.y_valid) return ST_OK;
    st = prepare(m);
    if (st != ST_OK) return st;
    if (solved) {
        st = me_outputs(m, ytmp);
        if (st != ST_OK) return st;
    }
    st = check_status(m);
    if (st != ST_OK) return st;
    bind_txup(m, &t);
    m->res[0] = ytmp;
    if (!solved && FN_OUTPUT(m->arg, m->res, m->iw, m->w, 0)) return fail(m, "output(): ", "evaluation error");
    if (!all_finite(ytmp, NY)) {
        int i;
        for (i = 0; i < NY && isfinite(ytmp[i]); i++) {}
        snprintf(buf, sizeof buf, "t = %.17g s: output %s is not finite", t, VAR_NAMES[VR_OUT0 + i]);
        return fail(m, buf, "");
    }
    memcpy(m->s.y, ytmp, sizeof(double) * NY);
    m->s.y_valid = 1;
    return ST_OK;
}

/* dx/dt of the continuous states at the current (t, x, u, p), into dx[0 .. NXC). */
static Status derivatives(Instance *m, double *dx) {
#if HAS_ME
    double t = m->s.t;
    Status st = prepare(m);
    if (st != ST_OK) return st;
    st = check_status(m);
    if (st != ST_OK) return st;
    bind_txup(m, &t);
    m->res[0] = dx;
    if (FN_DERIV(m->arg, m->res, m->iw, m->w, 0)) return fail(m, "derivative(): ", "evaluation error");
    if (!all_finite(dx, NXC)) {
        char buf[96];
        snprintf(buf, sizeof buf, "t = %.17g s: a state derivative is not finite", t);
        return fail(m, buf, "");
    }
    return ST_OK;
#else
    (void)dx;
    return fail(m, "derivative(): ", "this block has no continuous-time form");
#endif
}

/* ------------------------------------------------------------------ life cycle */

static void core_set_debug_logging(Instance *m, int logging_on, size_t n, const char *const cats[],
                                   const char *fname, Status *out) {
    size_t i;
    unsigned mask = 0;
    *out = ST_OK;
    if (n == 0) {
        mask = LOG_ERROR | LOG_CALLS;
    } else {
        for (i = 0; i < n; i++) {
            if (cats[i] && strcmp(cats[i], "logStatusError") == 0) {
                mask |= LOG_ERROR;
            } else if (cats[i] && strcmp(cats[i], "logCalls") == 0) {
                mask |= LOG_CALLS;
            } else {
                log_msg(m, ST_ERROR, LOG_ERROR,
                        "%s: unknown log category '%s' (known: logStatusError, logCalls)", fname,
                        cats[i] ? cats[i] : "(null)");
                *out = ST_ERROR;
                return;
            }
        }
    }
    m->logging_on = logging_on ? 1 : 0;
    m->categories = (logging_on ? mask : 0u) | LOG_ERROR; /* errors are always reported */
}

/* A new instance from `probe` (which holds the callbacks and the name), or NULL. */
static Instance *core_instantiate(Instance *probe, int kind, const char *token, int logging_on,
                                  const char *fname) {
    Instance *m;
    size_t len;
    probe->categories = LOG_ERROR;
    if (kind == K_ME && !HAS_ME) {
        log_msg(probe, ST_ERROR, LOG_ERROR, "%s: %s supports Co-Simulation only", fname, MODEL_IDENTIFIER);
        return NULL;
    }
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        log_msg(probe, ST_ERROR, LOG_ERROR, "GUID %s does not match this binary (%s)",
                token ? token : "(null)", MODEL_GUID);
        return NULL;
    }
    m = (Instance *)fmu_alloc(probe, 1, sizeof(Instance));
    if (!m) return NULL;
    memcpy(m, probe, sizeof *m);
    len = strlen(probe->name);
    m->name = (char *)fmu_alloc(m, len + 1, 1);
    if (!m->name) {
        fmu_free(m, m);
        return NULL;
    }
    memcpy(m->name, probe->name, len + 1);
    m->kind = kind;
    m->logging_on = logging_on ? 1 : 0;
    m->categories = logging_on ? (LOG_ERROR | LOG_CALLS) : LOG_ERROR;
    set_defaults(m);
    log_msg(m, ST_OK, LOG_CALLS, "%s: %s", fname, MODEL_IDENTIFIER);
    return m;
}

static void core_free_instance(Instance *m, const char *fname) {
    if (!m) return;
    log_msg(m, ST_OK, LOG_CALLS, "%s", fname);
    fmu_free(m, m->name);
    fmu_free(m, m);
}

static Status core_setup(Instance *m, double start, int stop_defined, double stop, const char *fname) {
    char buf[96];
    REQUIRE(m->s.mode == M_INSTANTIATED, fname);
    if (!isfinite(start)) {
        snprintf(buf, sizeof buf, "%g; expected a finite time", start);
        return failf(m, "%s: startTime = %s", fname, buf);
    }
    if (stop_defined && !(stop >= start)) {
        snprintf(buf, sizeof buf, "%g < startTime %g", stop, start);
        return failf(m, "%s: stopTime = %s", fname, buf);
    }
    m->s.t = start;
    m->s.y_valid = 0;
    log_msg(m, ST_OK, LOG_CALLS, "%s: startTime = %.17g", fname, start);
    return ST_OK;
}

static Status core_enter_init(Instance *m, const char *fname) {
    REQUIRE(m->s.mode == M_INSTANTIATED, fname);
    m->s.mode = M_INIT;
    m->s.y_valid = 0;
    log_msg(m, ST_OK, LOG_CALLS, "%s", fname);
    return ST_OK;
}

/* Leaves initialisation: step mode (Co-Simulation) or event mode (Model Exchange). */
static Status core_exit_init(Instance *m, const char *fname) {
    int rc;
    REQUIRE(m->s.mode == M_INIT, fname);
    for (rc = 0; rc < NP; rc++) {
        if (!(m->s.p[rc] >= P_MIN[rc] && m->s.p[rc] <= P_MAX[rc])) {
            return failf(m, "%s: parameter out of range or not finite: %s", fname, VAR_NAMES[VR_PAR0 + rc]);
        }
    }
    rc = eval_init(m);
    if (rc) return fail(m, "init(p) failed: ", rc == 2 ? "non-finite initial state" : "evaluation error");
    m->s.mode = m->kind == K_ME ? M_EVENT : M_STEP;
    m->s.y_valid = 0;
    log_msg(m, ST_OK, LOG_CALLS, "%s", fname);
    return ST_OK;
}

static Status core_terminate(Instance *m, const char *fname) {
    REQUIRE(m->s.mode == M_STEP || m->s.mode == M_ERROR || m->s.mode == M_EVENT ||
                m->s.mode == M_CONTINUOUS, fname);
    m->s.mode = M_TERMINATED;
    log_msg(m, ST_OK, LOG_CALLS, "%s", fname);
    return ST_OK;
}

static Status core_reset(Instance *m, const char *fname) {
    set_defaults(m);
    log_msg(m, ST_OK, LOG_CALLS, "%s", fname);
    return ST_OK;
}

/* ------------------------------------------------------------------ get / set */

static Status core_get_real(Instance *m, const unsigned vr[], size_t nvr, double value[], const char *fname) {
    size_t i;
    if (nvr == 0) return ST_OK;
    REQUIRE_STATE(fname);
    if (m->s.mode == M_INSTANTIATED) {
        /* only start values are available before initialisation */
        for (i = 0; i < nvr; i++) {
            if ((vr[i] >= (unsigned)VR_OUT0 && vr[i] < (unsigned)VR_PAR0) ||
                (vr[i] >= (unsigned)VR_X0 && vr[i] < (unsigned)N_VARS_ALL)) {
                return failf(m, "%s: outputs are not available before initialisation: %s", fname,
                             var_name(vr[i]));
            }
        }
    }
    for (i = 0; i < nvr; i++) {
        unsigned r = vr[i];
        int live = m->s.mode != M_ERROR && m->s.mode != M_TERMINATED;
        if (r < (unsigned)NU) {
            value[i] = m->s.u[r];
        } else if (r < (unsigned)VR_PAR0) {
            if (live) {
                Status st = refresh(m);
                if (st != ST_OK) return st;
            }
            value[i] = m->s.y[r - VR_OUT0];
        } else if (r < (unsigned)N_VARS) {
            value[i] = m->s.p[r - VR_PAR0];
        } else if (r < (unsigned)VR_DX0) {
            if (live) {
                Status st = prepare(m);
                if (st != ST_OK) return st;
            }
            value[i] = m->s.x[r - VR_X0];
        } else if (r < (unsigned)N_VARS_ALL) {
            double dx[NXC + 1];
            Status st = derivatives(m, dx);
            if (st != ST_OK) return st;
            value[i] = dx[r - VR_DX0];
        } else {
            char buf[32];
            snprintf(buf, sizeof buf, "%u", r);
            return failf(m, "%s: unknown value reference %s", fname, buf);
        }
    }
    return ST_OK;
}

static Status core_set_real(Instance *m, const unsigned vr[], size_t nvr, const double value[], const char *fname) {
    size_t i;
    char buf[256];
    if (nvr == 0) return ST_OK;
    REQUIRE(m->s.mode == M_INSTANTIATED || m->s.mode == M_INIT || m->s.mode == M_STEP ||
                m->s.mode == M_EVENT || m->s.mode == M_CONTINUOUS, fname);
    /* validate everything first, so that a rejected call changes nothing */
    for (i = 0; i < nvr; i++) {
        unsigned r = vr[i];
        double lo, hi;
        if (r < (unsigned)NU) {
            lo = U_MIN[r];
            hi = U_MAX[r];
        } else if (r >= (unsigned)VR_PAR0 && r < (unsigned)N_VARS) {
            lo = P_MIN[r - VR_PAR0];
            hi = P_MAX[r - VR_PAR0];
        } else if (r < (unsigned)VR_PAR0) {
            return failf(m, "%s: an output cannot be set: %s", fname, var_name(r));
        } else if (r < (unsigned)N_VARS_ALL) {
            return failf(m, "%s: a state or derivative cannot be set (use the continuous-state "
                            "functions): %s", fname, var_name(r));
        } else {
            snprintf(buf, sizeof buf, "%u", r);
            return failf(m, "%s: unknown value reference %s", fname, buf);
        }
        if (!isfinite(value[i])) {
            snprintf(buf, sizeof buf, "%s = %g; expected a finite number", var_name(r), value[i]);
            return failf(m, "%s: %s", fname, buf);
        }
        if (r >= (unsigned)VR_PAR0 && m->s.mode != M_INSTANTIATED && m->s.mode != M_INIT) {
            if (!P_TUNABLE[r - VR_PAR0]) {
                return failf(m, "%s: a fixed parameter (it only sets the initial state) "
                                "cannot be changed after initialisation: %s", fname, var_name(r));
            }
            if (m->s.mode == M_CONTINUOUS) {
                return failf(m, "%s: a parameter can only be changed in event mode, not in "
                                "continuous-time mode: %s", fname, var_name(r));
            }
        }
        if (value[i] < lo || value[i] > hi) {
            snprintf(buf, sizeof buf, "%s = %.17g; expected a value in [%.17g, %.17g]", var_name(r),
                     value[i], lo, hi);
            return failf(m, "%s: %s", fname, buf);
        }
    }
    for (i = 0; i < nvr; i++) {
        unsigned r = vr[i];
        if (r < (unsigned)NU) {
            m->s.u[r] = value[i];
        } else {
            m->s.p[r - VR_PAR0] = value[i];
        }
    }
    m->s.y_valid = 0;
    return ST_OK;
}

static Status no_variables(Instance *m, size_t nvr, const char *fname) {
    if (!m) return ST_ERROR;
    if (nvr == 0) return ST_OK;
    return failf(m, "%s: this FMU has no variables of that type", fname);
}

/* ------------------------------------------------------------------ FMU state */

static Status core_get_state(Instance *m, void **FMUstate, const char *fname) {
    State *copy;
    if (!FMUstate) return ST_ERROR;
    copy = (State *)*FMUstate;
    if (!copy) {
        copy = (State *)fmu_alloc(m, 1, sizeof(State));
        if (!copy) return failf(m, "%s: out of memory", fname);
    }
    memcpy(copy, &m->s, sizeof(State));
    *FMUstate = copy;
    return ST_OK;
}

static Status core_set_state(Instance *m, const void *FMUstate, const char *fname) {
    State incoming;
    const char *why;
    if (!FMUstate) return failf(m, "%s: FMUstate is NULL", fname);
    memcpy(&incoming, FMUstate, sizeof(State));
    if (!state_valid(&incoming, &why)) return failf(m, "%s: invalid FMU state: %s", fname, why);
    m->s = incoming;
    return ST_OK;
}

static Status core_free_state(Instance *m, void **FMUstate) {
    if (!FMUstate) return ST_ERROR;
    fmu_free(m, *FMUstate);
    *FMUstate = NULL;
    return ST_OK;
}

static size_t core_serialized_size(void) { return sizeof(StateHeader) + sizeof(State); }

static Status core_serialize(Instance *m, const void *FMUstate, unsigned char serializedState[], size_t size,
                             const char *fname) {
    StateHeader h;
    if (!FMUstate) return failf(m, "%s: FMUstate is NULL", fname);
    if (size < sizeof(StateHeader) + sizeof(State)) {
        return failf(m, "%s: buffer smaller than the serialized state size", fname);
    }
    memset(&h, 0, sizeof h);
    memcpy(h.magic, STATE_MAGIC, sizeof h.magic);
    strncpy(h.guid, MODEL_GUID, sizeof h.guid - 1);
    h.size = (unsigned long long)sizeof(State);
    memcpy(serializedState, &h, sizeof h);
    memcpy(serializedState + sizeof h, FMUstate, sizeof(State));
    return ST_OK;
}

/* The serialised bytes back into a state (allocated when *FMUstate is NULL), after checking that
   they are a state of this FMU. */
static Status core_deserialize(Instance *m, const unsigned char serializedState[], size_t size,
                               void **FMUstate, const char *fname) {
    StateHeader h;
    State body;
    State *copy;
    const char *why;
    if (!m || !FMUstate) return ST_ERROR;
    if (!serializedState) return failf(m, "%s: serializedState is NULL", fname);
    if (size != sizeof(StateHeader) + sizeof(State)) {
        return failf(m, "%s: size does not match this FMU's state", fname);
    }
    memcpy(&h, serializedState, sizeof h);
    if (memcmp(h.magic, STATE_MAGIC, sizeof h.magic) != 0 || strncmp(h.guid, MODEL_GUID, sizeof h.guid) != 0 ||
        h.size != (unsigned long long)sizeof(State)) {
        return failf(m, "%s: the bytes are not a state of this FMU (GUID or format)", fname);
    }
    memcpy(&body, serializedState + sizeof h, sizeof(State));
    if (!state_valid(&body, &why)) return failf(m, "%s: invalid FMU state: %s", fname, why);
    copy = (State *)*FMUstate;
    if (!copy) {
        copy = (State *)fmu_alloc(m, 1, sizeof(State));
        if (!copy) return failf(m, "%s: out of memory", fname);
    }
    memcpy(copy, &body, sizeof(State));
    *FMUstate = copy;
    return ST_OK;
}

/* ------------------------------------------------------------------ directional derivatives */

/* Row of an unknown in the Jacobian (-1: not an unknown here), for the interface of the instance:
   Co-Simulation: outputs; Model Exchange: derivatives, then outputs. */
static int unknown_row(const Instance *m, unsigned r) {
    if (r >= (unsigned)VR_OUT0 && r < (unsigned)VR_PAR0) return (int)(r - VR_OUT0) + (m->kind == K_ME ? NXC : 0);
    if (m->kind == K_ME && r >= (unsigned)VR_DX0 && r < (unsigned)N_VARS_ALL) return (int)(r - VR_DX0);
    return -1;
}

/* Column of a known: Co-Simulation: inputs; Model Exchange: states, then inputs. */
static int known_col(const Instance *m, unsigned r) {
    if (r < (unsigned)NU) return (int)r + (m->kind == K_ME ? NXC : 0);
    if (m->kind == K_ME && r >= (unsigned)VR_X0 && r < (unsigned)VR_DX0) return (int)(r - VR_X0);
    return -1;
}

/* The dense Co-Simulation Jacobian d y / d u at the current point (column-major, NY rows). */
static Status cs_jacobian(Instance *m) {
    double t = m->s.t;
    Status st = refresh(m); /* status check, and x0 in initialisation mode */
    if (st != ST_OK) return st;
#if HAS_JAC
    bind_txup(m, &t);
    m->res[0] = m->jac;
    if (FN_JAC(m->arg, m->res, m->iw, m->w, 0)) return fail(m, "jacobian(): ", "evaluation error");
    if (!all_finite(m->jac, NY * NU)) return fail(m, "jacobian(): ", "non-finite Jacobian");
#else
    (void)t;
    memset(m->jac, 0, sizeof m->jac);
#endif
    return ST_OK;
}

/* Model Exchange: J s from me_in (s over the columns [x; u]) into me_out (over the rows
   [dx/dt; y]), by CasADi's forward mode. */
static Status me_forward(Instance *m) {
#if HAS_ME
    double t = m->s.t;
    Status st = refresh(m);
    if (st != ST_OK) return st;
    bind_txup(m, &t);
    m->arg[4] = m->me_in;
    m->res[0] = m->me_out;
    if (FN_ME_FWD(m->arg, m->res, m->iw, m->w, 0)) return fail(m, "jacobian(): ", "evaluation error");
    if (!all_finite(m->me_out, ME_ROWS)) return fail(m, "jacobian(): ", "non-finite derivative");
    return ST_OK;
#else
    return fail(m, "jacobian(): ", "this block has no continuous-time form");
#endif
}

/* J seed (adjoint = 0: seed over the knowns, result over the unknowns) or J^T seed (adjoint = 1:
   seed over the unknowns, result over the knowns), J = d unknowns / d knowns, exact (CasADi). */
static Status core_derivative(Instance *m, const unsigned unknowns[], size_t n_unknown,
                              const unsigned knowns[], size_t n_known, const double seed[],
                              double sensitivity[], int adjoint, const char *fname) {
    size_t i, j;
    Status st;
    size_t n_seed = adjoint ? n_unknown : n_known;
    REQUIRE(in_mode(m, M_INIT, M_STEP, M_EVENT) || m->s.mode == M_CONTINUOUS, fname);
    for (i = 0; i < n_unknown; i++) {
        if (unknown_row(m, unknowns[i]) < 0) {
            return failf(m, "%s: unknowns must be %s; got %s", fname,
                         m->kind == K_ME ? "outputs or state derivatives" : "outputs", var_name(unknowns[i]));
        }
    }
    for (j = 0; j < n_known; j++) {
        if (known_col(m, knowns[j]) < 0) {
            return failf(m, "%s: knowns must be %s; got %s", fname,
                         m->kind == K_ME ? "inputs or states" : "inputs", var_name(knowns[j]));
        }
    }
    for (j = 0; j < n_seed; j++) {
        if (!isfinite(seed[j])) return failf(m, "%s: non-finite seed (element %u)", fname, (unsigned)j);
    }
    if (m->kind == K_ME && !adjoint) {
        /* one forward sweep with the seed scattered over [x; u] */
        memset(m->me_in, 0, sizeof m->me_in);
        for (j = 0; j < n_known; j++) m->me_in[known_col(m, knowns[j])] += seed[j];
        st = me_forward(m);
        if (st != ST_OK) return st;
        for (i = 0; i < n_unknown; i++) sensitivity[i] = m->me_out[unknown_row(m, unknowns[i])];
        return ST_OK;
    }
    if (m->kind == K_ME) {
        /* J^T w, one forward sweep per known: sensitivity_j = w . (J e_j) */
        for (j = 0; j < n_known; j++) {
            double acc = 0.0;
            memset(m->me_in, 0, sizeof m->me_in);
            m->me_in[known_col(m, knowns[j])] = 1.0;
            st = me_forward(m);
            if (st != ST_OK) return st;
            for (i = 0; i < n_unknown; i++) acc += m->me_out[unknown_row(m, unknowns[i])] * seed[i];
            sensitivity[j] = acc;
        }
        return ST_OK;
    }
    st = cs_jacobian(m);
    if (st != ST_OK) return st;
    if (!adjoint) {
        for (i = 0; i < n_unknown; i++) {
            double acc = 0.0;
            int row = unknown_row(m, unknowns[i]);
            for (j = 0; j < n_known; j++) acc += m->jac[(size_t)known_col(m, knowns[j]) * NY + row] * seed[j];
            sensitivity[i] = acc;
        }
    } else {
        for (j = 0; j < n_known; j++) {
            double acc = 0.0;
            int col = known_col(m, knowns[j]);
            for (i = 0; i < n_unknown; i++) acc += m->jac[(size_t)col * NY + unknown_row(m, unknowns[i])] * seed[i];
            sensitivity[j] = acc;
        }
    }
    return ST_OK;
}

/* ------------------------------------------------------------------ co-simulation */

static Status core_do_step(Instance *m, double t, double h, const char *fname) {
    char buf[192];
    REQUIRE(m->s.mode == M_STEP, fname);
    if (!(h > 0.0) || !isfinite(h)) {
        snprintf(buf, sizeof buf, "%g; expected a finite step > 0 s", h);
        return failf(m, "%s: communicationStepSize = %s", fname, buf);
    }
    if (!isfinite(t) || fabs(t - m->s.t) > TIME_TOLERANCE * fmax(1.0, fabs(m->s.t))) {
        snprintf(buf, sizeof buf, "%.17g does not match the FMU time %.17g s", t, m->s.t);
        return failf(m, "%s: currentCommunicationPoint %s", fname, buf);
    }
    if (m->s.h_step > 0.0 && fabs(h - m->s.h_step) <= STEP_TOLERANCE * m->s.h_step) {
        h = m->s.h_step;
    } else {
        m->s.h_step = h;
    }
    m->s.t = t;
    m->s.y_valid = 0;
    {
        /* the status only: the outputs are computed when they are read */
        Status st = check_status(m);
        if (st != ST_OK) return st;
    }
    m->arg[0] = &t;
    m->arg[1] = &h;
    m->arg[2] = m->s.x;
    m->arg[3] = m->s.u;
    m->arg[4] = m->s.p;
    m->res[0] = m->xtmp;
    if (FN_UPDATE(m->arg, m->res, m->iw, m->w, 0)) return fail(m, "update(): ", "evaluation error");
    if (!all_finite(m->xtmp, NX)) {
        snprintf(buf, sizeof buf, "t = %.17g s, h = %.17g s: the new state is not finite", t, h);
        return failf(m, "%s: %s", fname, buf);
    }
    memcpy(m->s.x, m->xtmp, sizeof(double) * NX);
    m->s.t = t + h;
    m->s.y_valid = 0;
    log_msg(m, ST_OK, LOG_CALLS, "%s: t = %.17g, h = %.17g", fname, t, h);
    return ST_OK;
}

/* ------------------------------------------------------------------ model exchange */

static Status require_me(Instance *m, const char *fname) {
    if (m->kind != K_ME) return failf(m, "%s: this instance was created for Co-Simulation", fname);
    return ST_OK;
}

static Status core_enter_event_mode(Instance *m, const char *fname) {
    if (require_me(m, fname) != ST_OK) return ST_ERROR;
    REQUIRE(m->s.mode == M_EVENT || m->s.mode == M_CONTINUOUS, fname);
    m->s.mode = M_EVENT;
    return ST_OK;
}

/* Event iteration: the model has no discrete states and no events, so there is nothing to do. */
static Status core_update_discrete(Instance *m, const char *fname) {
    if (require_me(m, fname) != ST_OK) return ST_ERROR;
    REQUIRE(m->s.mode == M_EVENT, fname);
    return ST_OK;
}

static Status core_enter_continuous(Instance *m, const char *fname) {
    if (require_me(m, fname) != ST_OK) return ST_ERROR;
    REQUIRE(m->s.mode == M_EVENT, fname);
    m->s.mode = M_CONTINUOUS;
    return ST_OK;
}

static Status core_completed_step(Instance *m, const char *fname) {
    if (require_me(m, fname) != ST_OK) return ST_ERROR;
    REQUIRE(m->s.mode == M_CONTINUOUS, fname);
    return ST_OK;
}

static Status core_set_time(Instance *m, double t, const char *fname) {
    if (require_me(m, fname) != ST_OK) return ST_ERROR;
    REQUIRE(m->s.mode == M_EVENT || m->s.mode == M_CONTINUOUS, fname);
    if (!isfinite(t)) return failf(m, "%s: time = %g; expected a finite time", fname, t);
    m->s.t = t;
    m->s.y_valid = 0;
    return ST_OK;
}

static Status check_nx(Instance *m, size_t nx, const char *fname) {
    if (nx != (size_t)NXC) return failf(m, "%s: %u continuous states requested; the FMU has %d", fname, (unsigned)nx, NXC);
    return ST_OK;
}

static Status core_set_states(Instance *m, const double x[], size_t nx, const char *fname) {
    if (require_me(m, fname) != ST_OK || check_nx(m, nx, fname) != ST_OK) return ST_ERROR;
    REQUIRE(m->s.mode == M_CONTINUOUS, fname);
    if (!all_finite(x, NXC)) return failf(m, "%s: a continuous state is not finite", fname);
    memcpy(m->s.x, x, sizeof(double) * NXC);
    m->s.y_valid = 0;
    return ST_OK;
}

static Status core_get_states(Instance *m, double x[], size_t nx, const char *fname) {
    Status st;
    if (require_me(m, fname) != ST_OK || check_nx(m, nx, fname) != ST_OK) return ST_ERROR;
    REQUIRE(in_mode(m, M_INIT, M_EVENT, M_CONTINUOUS) || m->s.mode == M_TERMINATED, fname);
    st = prepare(m);
    if (st != ST_OK) return st;
    memcpy(x, m->s.x, sizeof(double) * NXC);
    return ST_OK;
}

static Status core_get_derivatives(Instance *m, double dx[], size_t nx, const char *fname) {
    if (require_me(m, fname) != ST_OK || check_nx(m, nx, fname) != ST_OK) return ST_ERROR;
    REQUIRE(in_mode(m, M_INIT, M_EVENT, M_CONTINUOUS) || m->s.mode == M_TERMINATED, fname);
    return derivatives(m, dx);
}

/* Nominal magnitudes of the continuous states (STATE_NOMINAL, from the block). */
static Status core_get_nominals(Instance *m, double nominal[], size_t nx, const char *fname) {
    if (require_me(m, fname) != ST_OK || check_nx(m, nx, fname) != ST_OK) return ST_ERROR;
    memcpy(nominal, X_NOMINAL, sizeof(double) * NXC);
    return ST_OK;
}

static Status core_event_indicators(Instance *m, size_t n, const char *fname) {
    if (n == 0) return ST_OK;
    return failf(m, "%s: the model is event-free (no event indicators); %u requested", fname, (unsigned)n);
}

#endif
