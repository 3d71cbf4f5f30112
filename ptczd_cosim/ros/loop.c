/*
 * The hot path of the DDS loop's two ends (ptczd-cosim robot / controller), in C: the samples
 * a side publishes and takes, its inbox of pending samples, its inputs and its steps, so that a
 * period runs no Python between the arrival of a sample and the publication of what follows
 * from it (see inbox.py for the Python side and the rules).
 *
 * DDS calls go to the Cyclone DDS library the Python binding loaded (its function pointers are
 * given in pt_loop), on the entities the binding created: a sample is written and taken as the
 * binding's sertype holds it, a container {CDR bytes, size} with the 4-byte encapsulation header.
 * The steps go to the master's compiled runner (ptczd_master_run), the inputs to the FMUs' own
 * fmi2SetReal, as the master and Part do.
 *
 * A sample decodes as inbox.Codec.decode does: XCDR1 little endian, header.stamp with nanosec
 * < 1e9, header.frame_id equal to the expected one, the three doubles of a Point or Vector3, or
 * for a JointState the names skipped and each mapped sequence of exactly the wanted length; every
 * mapped value finite. Anything else is rejected (counted as malformed, its bytes kept for the
 * report, which Codec.decode explains).
 */

#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

#define PT_EXPORT __attribute__((visibility("default")))

/* dds_sample_info_t of Cyclone DDS (dds/dds.h) */
typedef struct {
    int32_t sample_state, view_state, instance_state;
    bool valid_data;
    int64_t source_timestamp;
    uint64_t instance_handle, publication_handle;
    uint32_t disposed_generation_count, no_writers_generation_count;
    uint32_t sample_rank, generation_rank, absolute_generation_rank;
} pt_info;

/* the Python binding's sample container (its sertype's sample) */
typedef struct {
    void *usample;
    size_t usample_size;
} pt_container;

typedef int32_t (*pt_write_fn)(int32_t writer, const void *sample);
typedef int32_t (*pt_take_fn)(int32_t reader, void **buf, pt_info *si, size_t bufsz, uint32_t maxs);
typedef int32_t (*pt_wait_fn)(int32_t waitset, intptr_t *xs, size_t nxs, int64_t reltimeout);
typedef void (*pt_free_fn)(void *p);
typedef int (*pt_run_fn)(void *runner, long long j_begin, long long j_end, long long n_steps);
typedef int (*pt_set_real_fn)(void *c, const unsigned int *vr, size_t n, const double *value);

enum { C_RECEIVED, C_USED, C_DUPLICATE, C_LATE, C_SKIPPED, C_MALFORMED, N_COUNTS };
#define N_REJECTED 5
#define TAKE_BATCH 16

typedef struct {
    int32_t writer;
    unsigned char *buf; /* the sample's bytes, the stamp and values written in place */
    int64_t size;
    int64_t n;
    int64_t *offset; /* byte offset of each value in buf */
    int64_t *slot;   /* the runner's slot of each value */
} pt_pub;

typedef struct {
    int32_t reader;
    int32_t joint_state; /* 0: PointStamped / Vector3Stamped (3 doubles), 1: JointState */
    const unsigned char *frame;
    int64_t frame_len;
    int64_t lengths[3]; /* JointState: values wanted in position, velocity, effort (0: any) */
    int64_t n;          /* values decoded */
    int64_t *order;     /* value i = flat[order[i]] (flat: the 3 doubles, or the wanted sequences) */
    int64_t n_links;    /* the route: inputs[dst] = factor * values[src] + offset */
    int64_t plain;      /* every factor 1 and offset 0: inputs[dst] = values[src] (as Route) */
    int64_t *src, *dst;
    double *factor, *offset;
    int64_t keep; /* pending samples kept */
    int64_t count;
    int64_t *p_stamp; /* pending, oldest first */
    double *p_values; /* keep x n */
    int64_t *p_arrival, *p_transport, *p_source; /* taken (monotonic), taken - written, written
                                                 * (the source timestamp, CLOCK_REALTIME) */
    int64_t last_used;
    int64_t counts[N_COUNTS];
    int64_t n_rejected;
    int64_t rej_cap;
    unsigned char *rejected; /* N_REJECTED x rej_cap */
    int64_t *rej_len;        /* its full length (bytes beyond rej_cap not kept) */
} pt_sub;

typedef struct {
    pt_set_real_fn set_real;
    void *comp;
    unsigned int *vr;
    int64_t n;
    int64_t *pos; /* index into the inputs of each value */
    double *buf;
} pt_setter;

typedef struct {
    pt_write_fn write;
    pt_take_fn take;
    pt_wait_fn wait;
    pt_free_fn dds_free;
    pt_run_fn run;
    void *runner;
    double *v; /* the runner's slots */
    int64_t n_steps;
    double t0, h;
    int64_t *stamps; /* stamp of point k, 0 .. n_steps */
    int64_t n_pub;
    pt_pub *pub;
    int64_t n_sub;
    pt_sub *sub;
    int64_t n_set;
    pt_setter *set;
    double *inputs;
    int32_t waitset;
    int64_t last_arrival_ns;
    int64_t dds_error;   /* the last negative DDS return code */
    int64_t fmi_status;  /* the status of a failed fmi2SetReal */
    int64_t fmi_setter;  /* which setter */
    int64_t last_tip_ns; /* when the first topic's sample of the last set used was taken */
    int32_t work_prio;   /* SCHED_FIFO priority from a complete set to the command published */
    int32_t wait_prio;   /* and while waiting for the next set (0: both left as they are) */
} pt_loop;

#define NONE INT64_MIN

static int64_t now_ns(clockid_t clock) {
    struct timespec ts;
    clock_gettime(clock, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

PT_EXPORT int64_t pt_monotonic_ns(void) { return now_ns(CLOCK_MONOTONIC); }

/* the calling thread to SCHED_FIFO priority prio (0: unchanged) */
static void set_fifo(int32_t prio) {
    if (prio > 0) {
        struct sched_param sp = {.sched_priority = prio};
        pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    }
}

/* ------------------------------------------------------------------ publishing */
PT_EXPORT int pt_publish(pt_loop *L, int64_t stamp) {
    int32_t sec = (int32_t)(stamp >= 0 ? stamp / 1000000000LL : -((-stamp + 999999999LL) / 1000000000LL));
    uint32_t nsec = (uint32_t)(stamp - (int64_t)sec * 1000000000LL);
    int rc = 0;
    for (int64_t t = 0; t < L->n_pub; t++) { /* every sample composed first, then written */
        pt_pub *p = &L->pub[t];
        memcpy(p->buf + 4, &sec, 4);
        memcpy(p->buf + 8, &nsec, 4);
        for (int64_t i = 0; i < p->n; i++) memcpy(p->buf + p->offset[i], &L->v[p->slot[i]], 8);
    }
    for (int64_t t = 0; t < L->n_pub; t++) {
        pt_container c = {L->pub[t].buf, (size_t)L->pub[t].size};
        int32_t r = L->write(L->pub[t].writer, &c);
        if (r < 0) {
            L->dds_error = r;
            rc = -1;
        }
    }
    return rc;
}

/* ------------------------------------------------------------------ decoding */
static uint32_t u32_at(const unsigned char *d, int64_t at) {
    uint32_t x;
    memcpy(&x, d + at, 4);
    return x;
}

/* the uint32 at the next 4-aligned position of rel (relative to the data after the
 * encapsulation); -1 when it runs past the end */
static int64_t next_u32(const unsigned char *d, int64_t size, int64_t *rel, uint32_t *x) {
    *rel += (4 - *rel % 4) % 4;
    if (*rel + 8 > size) return -1;
    *x = u32_at(d, *rel + 4);
    *rel += 4;
    return 0;
}

/* decode into values (sub->n); 0 or -1 (malformed) */
static int decode(const pt_sub *s, const unsigned char *d, int64_t size, int64_t *stamp,
                  double *values) {
    static const unsigned char cdr_le[4] = {0, 1, 0, 0};
    double flat[3 * 64];
    int64_t n_flat = 0;
    if (size < 16 || memcmp(d, cdr_le, 4) != 0) return -1;
    int32_t sec;
    uint32_t nsec, flen;
    memcpy(&sec, d + 4, 4);
    memcpy(&nsec, d + 8, 4);
    flen = u32_at(d, 12);
    if (nsec >= 1000000000u) return -1;
    int64_t pos = 16 + (int64_t)flen;
    if (flen < 1 || pos > size || d[pos - 1] != 0) return -1;
    if ((int64_t)flen - 1 != s->frame_len || memcmp(d + 16, s->frame, (size_t)s->frame_len) != 0)
        return -1;
    int64_t rel = pos - 4;
    if (!s->joint_state) {
        rel += (8 - rel % 8) % 8;
        int64_t start = rel + 4;
        if (start + 24 > size) return -1;
        memcpy(flat, d + start, 24);
        n_flat = 3;
    } else {
        uint32_t n_names, x;
        if (next_u32(d, size, &rel, &n_names) < 0) return -1;
        if ((int64_t)n_names > size) return -1;
        for (uint32_t i = 0; i < n_names; i++) {
            if (next_u32(d, size, &rel, &x) < 0) return -1;
            rel += x;
            if (rel + 4 > size) return -1;
        }
        for (int q = 0; q < 3; q++) {
            uint32_t n;
            if (next_u32(d, size, &rel, &n) < 0) return -1;
            int64_t want = s->lengths[q];
            if (want && (int64_t)n != want) return -1;
            if (n) {
                rel += (8 - rel % 8) % 8;
                int64_t end = rel + 8 * (int64_t)n;
                if (end + 4 > size) return -1;
                if (want) {
                    if (n_flat + want > (int64_t)(sizeof flat / sizeof flat[0])) return -1;
                    memcpy(flat + n_flat, d + rel + 4, (size_t)(8 * want));
                    n_flat += want;
                }
                rel = end;
            }
        }
    }
    for (int64_t i = 0; i < s->n; i++) {
        if (s->order[i] >= n_flat) return -1;
        values[i] = flat[s->order[i]];
        if (!isfinite(values[i])) return -1;
    }
    *stamp = (int64_t)sec * 1000000000LL + nsec;
    return 0;
}

/* ------------------------------------------------------------------ the inbox */
static int64_t find(const pt_sub *s, int64_t stamp) {
    for (int64_t i = 0; i < s->count; i++)
        if (s->p_stamp[i] == stamp) return i;
    return -1;
}

static void drop(pt_sub *s, int64_t i) {
    int64_t m = s->count - i - 1;
    memmove(s->p_stamp + i, s->p_stamp + i + 1, (size_t)m * sizeof(int64_t));
    memmove(s->p_arrival + i, s->p_arrival + i + 1, (size_t)m * sizeof(int64_t));
    memmove(s->p_transport + i, s->p_transport + i + 1, (size_t)m * sizeof(int64_t));
    memmove(s->p_source + i, s->p_source + i + 1, (size_t)m * sizeof(int64_t));
    memmove(s->p_values + i * s->n, s->p_values + (i + 1) * s->n, (size_t)(m * s->n) * sizeof(double));
    s->count--;
}

static void reject(pt_sub *s, const unsigned char *d, int64_t size) {
    s->counts[C_MALFORMED]++;
    if (s->n_rejected < N_REJECTED) {
        int64_t k = s->n_rejected++;
        memcpy(s->rejected + k * s->rej_cap, d, (size_t)(size < s->rej_cap ? size : s->rej_cap));
        s->rej_len[k] = size;
    }
}

/* a taken sample into the inbox: 1 if new and valid */
static int accept(pt_loop *L, pt_sub *s, const pt_info *info, const pt_container *c) {
    double values[3 * 64];
    int64_t stamp, now = now_ns(CLOCK_MONOTONIC);
    s->counts[C_RECEIVED]++;
    if ((int64_t)c->usample_size > INT32_MAX || s->n > 3 * 64 ||
        decode(s, c->usample, (int64_t)c->usample_size, &stamp, values) < 0) {
        reject(s, c->usample, (int64_t)c->usample_size);
        return 0;
    }
    bool pending = find(s, stamp) >= 0;
    if (stamp <= s->last_used || pending) {
        s->counts[stamp == s->last_used || pending ? C_DUPLICATE : C_LATE]++;
        return 0;
    }
    int64_t at = s->count; /* kept sorted: after every older stamp */
    while (at > 0 && s->p_stamp[at - 1] > stamp) at--;
    if (s->count == s->keep) { /* full: the oldest goes (or the new one, if it is older still) */
        s->counts[C_SKIPPED]++;
        L->last_arrival_ns = now;
        if (at == 0) return 1; /* kept and dropped at once, as Inbox counts it */
        drop(s, 0);
        at--;
    }
    int64_t m = s->count - at;
    memmove(s->p_stamp + at + 1, s->p_stamp + at, (size_t)m * sizeof(int64_t));
    memmove(s->p_arrival + at + 1, s->p_arrival + at, (size_t)m * sizeof(int64_t));
    memmove(s->p_transport + at + 1, s->p_transport + at, (size_t)m * sizeof(int64_t));
    memmove(s->p_source + at + 1, s->p_source + at, (size_t)m * sizeof(int64_t));
    memmove(s->p_values + (at + 1) * s->n, s->p_values + at * s->n, (size_t)(m * s->n) * sizeof(double));
    s->p_stamp[at] = stamp;
    s->p_arrival[at] = now;
    s->p_transport[at] = now_ns(CLOCK_REALTIME) - info->source_timestamp;
    s->p_source[at] = info->source_timestamp;
    memcpy(s->p_values + at * s->n, values, (size_t)s->n * sizeof(double));
    s->count++;
    L->last_arrival_ns = now;
    return 1;
}

/* take every sample waiting; the number of valid new ones (negative: a DDS error) */
PT_EXPORT int64_t pt_poll(pt_loop *L) {
    int64_t fresh = 0;
    for (int64_t t = 0; t < L->n_sub; t++) {
        pt_sub *s = &L->sub[t];
        for (;;) {
            pt_container c[TAKE_BATCH];
            void *ptr[TAKE_BATCH];
            pt_info info[TAKE_BATCH];
            memset(c, 0, sizeof c);
            for (int i = 0; i < TAKE_BATCH; i++) ptr[i] = &c[i];
            int32_t got = L->take(s->reader, ptr, info, TAKE_BATCH, TAKE_BATCH);
            if (got < 0) {
                L->dds_error = got;
                return -1;
            }
            for (int32_t i = 0; i < got; i++) {
                if (info[i].valid_data) fresh += accept(L, s, &info[i], &c[i]);
                if (c[i].usample) L->dds_free(c[i].usample);
            }
            if (got < TAKE_BATCH) break;
        }
    }
    return fresh;
}

static bool all_have(const pt_loop *L, int64_t stamp) {
    for (int64_t t = 1; t < L->n_sub; t++)
        if (find(&L->sub[t], stamp) < 0) return false;
    return true;
}

/* the oldest stamp every topic has pending, or NONE */
PT_EXPORT int64_t pt_complete(const pt_loop *L) {
    const pt_sub *s = &L->sub[0];
    for (int64_t i = 0; i < s->count; i++)
        if (all_have(L, s->p_stamp[i])) return s->p_stamp[i];
    return NONE;
}

/* the newest stamp <= stamp every topic has pending, or NONE */
PT_EXPORT int64_t pt_newest_complete_not_after(const pt_loop *L, int64_t stamp) {
    const pt_sub *s = &L->sub[0];
    int64_t best = NONE;
    for (int64_t i = 0; i < s->count; i++)
        if (s->p_stamp[i] <= stamp && all_have(L, s->p_stamp[i])) best = s->p_stamp[i];
    return best;
}

/* the newest pending stamp of any topic, or NONE */
PT_EXPORT int64_t pt_newest(const pt_loop *L) {
    int64_t best = NONE;
    for (int64_t t = 0; t < L->n_sub; t++)
        if (L->sub[t].count && L->sub[t].p_stamp[L->sub[t].count - 1] > best)
            best = L->sub[t].p_stamp[L->sub[t].count - 1];
    return best;
}

/* arrival, transport and source timestamp (ns) of the first topic's pending sample of stamp;
 * -1 if none */
PT_EXPORT int pt_arrival(const pt_loop *L, int64_t stamp, int64_t *out) {
    int64_t i = find(&L->sub[0], stamp);
    if (i < 0) return -1;
    out[0] = L->sub[0].p_arrival[i];
    out[1] = L->sub[0].p_transport[i];
    out[2] = L->sub[0].p_source[i];
    return 0;
}

/* the pending samples of stamp into the inputs, used; the older ones dropped (skipped) */
PT_EXPORT void pt_use(pt_loop *L, int64_t stamp) {
    for (int64_t t = 0; t < L->n_sub; t++) {
        pt_sub *s = &L->sub[t];
        int64_t i = find(s, stamp);
        if (i < 0) continue;
        const double *x = s->p_values + i * s->n;
        for (int64_t k = 0; k < s->n_links; k++)
            L->inputs[s->dst[k]] = s->plain ? x[s->src[k]] : s->factor[k] * x[s->src[k]] + s->offset[k];
        s->counts[C_SKIPPED] += i;
        for (int64_t k = 0; k <= i; k++) drop(s, 0);
        s->last_used = stamp;
        s->counts[C_USED]++;
    }
}

/* drop the pending samples of stamp unused (late) */
PT_EXPORT void pt_discard(pt_loop *L, int64_t stamp) {
    for (int64_t t = 0; t < L->n_sub; t++) {
        int64_t i = find(&L->sub[t], stamp);
        if (i >= 0) {
            drop(&L->sub[t], i);
            L->sub[t].counts[C_LATE]++;
        }
    }
}

/* the inputs into the FMUs; 0, or -1 when an fmi2SetReal failed (worse than a warning) */
PT_EXPORT int pt_set_inputs(pt_loop *L) {
    for (int64_t g = 0; g < L->n_set; g++) {
        pt_setter *s = &L->set[g];
        for (int64_t i = 0; i < s->n; i++) s->buf[i] = L->inputs[s->pos[i]];
        int status = s->set_real(s->comp, s->vr, (size_t)s->n, s->buf);
        if (status > 1) {
            L->fmi_status = status;
            L->fmi_setter = g;
            return -1;
        }
    }
    return 0;
}

/* ------------------------------------------------------------------ the controller */
enum {
    CYCLE_STEPPED = 0, /* a set used, a step made and its command published */
    CYCLE_WAITED = 1,  /* nothing complete within the wait (out[5]: silence in ns) */
    CYCLE_SILENT = 2,  /* silent for longer than the watchdog (out[5]) */
    CYCLE_STOPPED = 3, /* the run stopped in a step (the runner's failure) */
    CYCLE_DONE = 4,    /* the stop time reached while stepping through a gap */
    CYCLE_INPUTS = 5,  /* an fmi2SetReal failed */
    CYCLE_DDS = 6      /* a DDS call failed (dds_error) */
};

/* the periods up to k stepped (those without samples on the held inputs), the set of stamp
 * used, one step, its command published: CYCLE_STEPPED, CYCLE_STOPPED (in the step),
 * STOPPED_IN_GAP, CYCLE_DONE, CYCLE_INPUTS or CYCLE_DDS; out[1], out[2], out[4] and out[6] */
#define STOPPED_IN_GAP 100
static int controller_step(pt_loop *L, int64_t *j, int64_t k, int64_t stamp,
                           const int64_t *at, int64_t *out) {
    while (*j < k && *j < L->n_steps) { /* samples of some periods missing */
        out[4]++;
        if (L->run(L->runner, *j, *j + 1, L->n_steps)) return STOPPED_IN_GAP;
        (*j)++;
    }
    if (*j >= L->n_steps) return CYCLE_DONE;
    out[1] = now_ns(CLOCK_MONOTONIC);
    pt_use(L, stamp);
    if (pt_set_inputs(L) < 0) return CYCLE_INPUTS;
    int stopped = L->run(L->runner, *j, *j + 1, L->n_steps);
    if (!stopped) {
        (*j)++;
        if (pt_publish(L, L->stamps[*j]) < 0) return CYCLE_DDS;
    }
    out[2] = now_ns(CLOCK_MONOTONIC);
    out[6] = stopped ? 0 : now_ns(CLOCK_REALTIME) - at[2];
    return stopped ? CYCLE_STOPPED : CYCLE_STEPPED;
}

/* One cycle of the controller at point *j: wait (up to a period) for the oldest complete set not
 * older than *j, step through the points it skipped (gap), use it, step and publish the command
 * stamped with the new point. Within set_spin_ns of the last sample's arrival, and from set_spin_ns
 * before the next set is due (a period after the last one's tip) to set_spin_ns after, it takes
 * again at once instead of waiting (a wake-up from the wait set costs more than that).
 * out: [arrival, begin, end, transport, gap, silent, written to published (the command's
 * publication after the first topic's sample was written, on CLOCK_REALTIME)]; arrival 0 when
 * no set was used (a wait, or a stop while stepping through a gap). */
PT_EXPORT int pt_controller_cycle(pt_loop *L, int64_t *j, int64_t watchdog_ns, int64_t h_ns,
                                  int64_t set_spin_ns, int64_t *out) {
    int64_t start = now_ns(CLOCK_MONOTONIC);
    out[0] = 0;
    out[4] = 0;
    for (;;) {
        if (pt_poll(L) < 0) return CYCLE_DDS;
        int64_t stamp = pt_complete(L);
        if (stamp == NONE) {
            int64_t silent = now_ns(CLOCK_MONOTONIC) - L->last_arrival_ns;
            out[5] = silent;
            int64_t now = now_ns(CLOCK_MONOTONIC);
            /* the next set is due a period after the last one's tip: from set_spin before */
            int64_t due = L->last_tip_ns ? L->last_tip_ns + h_ns - set_spin_ns : INT64_MAX;
            bool spin = (silent >= 0 && silent < set_spin_ns) /* a set coming in */
                        || (now >= due && now <= due + 2 * set_spin_ns); /* one due */
            /* back to the caller at least once a period (its Ctrl-C, the peer's leaving), also
             * while samples come that never complete a set */
            bool late = now - start > h_ns;
            if (spin && !late) continue; /* take again at once */
            if (silent > watchdog_ns) return CYCLE_SILENT;
            if (late) return CYCLE_WAITED;
            int64_t timeout = watchdog_ns - silent + 1;
            if (timeout > h_ns) timeout = h_ns;
            if (due > now && due - now < timeout) timeout = due - now; /* wake to spin */
            int32_t n = L->wait(L->waitset, NULL, 0, timeout);
            if (n < 0) {
                L->dds_error = n;
                return CYCLE_DDS;
            }
            if (n == 0 && now_ns(CLOCK_MONOTONIC) < due) return CYCLE_WAITED;
            continue;
        }
        int64_t k = (int64_t)nearbyint(((double)stamp / 1e9 - L->t0) / L->h);
        int64_t at[3];
        pt_arrival(L, stamp, at);
        if (k < *j) { /* an old set completed late: not used */
            pt_discard(L, stamp);
            continue;
        }
        /* from here to the command's publication above the DDS threads (which preempt a
         * spinning wait), then back below them */
        set_fifo(L->work_prio);
        int rc = controller_step(L, j, k, stamp, at, out);
        set_fifo(L->wait_prio);
        if (rc == STOPPED_IN_GAP) return CYCLE_STOPPED;
        if (rc != CYCLE_STEPPED && rc != CYCLE_STOPPED) return rc;
        L->last_tip_ns = at[0];
        out[0] = at[0];
        out[3] = at[1];
        return rc;
    }
}

/* ------------------------------------------------------------------ the robot */
/* Sleep until deadline - spin_ns on the monotonic clock (absolute), then spin to the deadline;
 * the time woken. */
PT_EXPORT int64_t pt_wait_until(int64_t deadline, int64_t spin_ns) {
    int64_t sleep_to = deadline - spin_ns;
    struct timespec ts = {(time_t)(sleep_to / 1000000000LL), (long)(sleep_to % 1000000000LL)};
    if (sleep_to > now_ns(CLOCK_MONOTONIC))
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
        } /* a signal handler ran: sleep on to the same absolute time */
    int64_t now = now_ns(CLOCK_MONOTONIC);
    while (now < deadline) now = now_ns(CLOCK_MONOTONIC);
    return now;
}

/* The first half of the robot's period k: (paced: wait for its deadline,) publish the outputs
 * stamped t_k, take what came. out: [wake]. 0, or CYCLE_DDS. */
PT_EXPORT int pt_robot_begin(pt_loop *L, int64_t k, int64_t deadline, int64_t spin_ns,
                             int paced, int64_t *out) {
    out[0] = paced ? pt_wait_until(deadline, spin_ns) : now_ns(CLOCK_MONOTONIC);
    if (pt_publish(L, L->stamps[k]) < 0) return CYCLE_DDS;
    if (pt_poll(L) < 0) return CYCLE_DDS;
    return 0;
}

/* The second half: (until wait_until, if the command of t_k is not in, wait for it,) the newest
 * complete command not for a later period used (none at k = 0: the first command is in
 * already), the inputs set, one step. out: [fresh (the command of t_k), end]. CYCLE_STEPPED,
 * CYCLE_STOPPED, CYCLE_INPUTS or CYCLE_DDS. */
PT_EXPORT int pt_robot_finish(pt_loop *L, int64_t k, int64_t wait_until, int64_t *out) {
    int64_t want = L->stamps[k];
    int64_t stamp = k ? pt_newest_complete_not_after(L, want) : NONE;
    while (k && stamp != want) {
        int64_t left = wait_until - now_ns(CLOCK_MONOTONIC);
        if (left <= 0) break;
        int32_t n = L->wait(L->waitset, NULL, 0, left);
        if (n < 0) {
            L->dds_error = n;
            return CYCLE_DDS;
        }
        if (n == 0) break;
        if (pt_poll(L) < 0) return CYCLE_DDS;
        stamp = pt_newest_complete_not_after(L, want);
    }
    if (stamp != NONE) pt_use(L, stamp);
    out[0] = k == 0 || stamp == want;
    int rc = CYCLE_STEPPED;
    if (pt_set_inputs(L) < 0)
        rc = CYCLE_INPUTS;
    else if (L->run(L->runner, k, k + 1, L->n_steps))
        rc = CYCLE_STOPPED;
    out[1] = now_ns(CLOCK_MONOTONIC);
    return rc;
}
