/*
 * LD_PRELOAD shim that lets the Debian 12 User-Mode Linux kernel (6.1) run on hosts whose
 * XSAVE area is larger than the 832 bytes UML 6.1 reserves for a task's FPU state
 * (any host with AVX-512 or AMX).
 *
 * Why: UML saves/restores each guest task's FPU state with
 * ptrace(PTRACE_GETREGSET/PTRACE_SETREGSET, NT_X86_XSTATE) using its fixed 832-byte buffer.
 * GETREGSET truncates silently, but the host kernel's SETREGSET insists on a buffer of the
 * host's full XSAVE size and returns EFAULT otherwise, so the first guest process dies with
 * "userspace - ptrace set fp regs failed, errno = 14" and the guest kernel panics.
 *
 * What: for NT_X86_XSTATE only, every GETREGSET reads the host's full state into a private
 * buffer kept per UML buffer address (one per guest task) and copies UML's share to it;
 * every SETREGSET overlays UML's share (legacy FPU/SSE, XSAVE header, AVX) on that full
 * state and writes the full size. The extended components (AVX-512, PKRU, ...) are thus
 * saved and restored per guest task too. All other ptrace requests pass through untouched.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <elf.h>
#include <errno.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ptrace.h>
#include <sys/types.h>
#include <sys/uio.h>

#define PROBE_SIZE (64 * 1024)
#define SLOTS 4096

typedef long (*ptrace_fn)(int, pid_t, void *, void *);

static ptrace_fn real_ptrace;
static size_t host_size; /* 0 = not probed yet */
static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;

struct slot {
    void *key;
    unsigned char *state;
};
static struct slot slots[SLOTS];

static ptrace_fn get_real(void)
{
    if (!real_ptrace)
        real_ptrace = (ptrace_fn)dlsym(RTLD_NEXT, "ptrace");
    return real_ptrace;
}

/* Full state buffer kept for UML buffer `key` (allocated on first use), NULL if out of memory. */
static unsigned char *state_for(void *key)
{
    size_t h = ((uintptr_t)key >> 4) % SLOTS;
    for (size_t i = 0; i < SLOTS; i++) {
        struct slot *s = &slots[(h + i) % SLOTS];
        if (s->key == key)
            return s->state;
        if (s->key == NULL) {
            s->state = calloc(1, host_size);
            if (!s->state)
                return NULL;
            s->key = key;
            return s->state;
        }
    }
    return NULL; /* table full: caller falls back to a fresh read */
}

static long probe(pid_t pid)
{
    unsigned char *buf = malloc(PROBE_SIZE);
    struct iovec iov = {buf, PROBE_SIZE};
    long rc;
    if (!buf) {
        errno = ENOMEM;
        return -1;
    }
    rc = get_real()(PTRACE_GETREGSET, pid, (void *)NT_X86_XSTATE, &iov);
    if (rc == 0)
        host_size = iov.iov_len;
    free(buf);
    return rc;
}

long ptrace(enum __ptrace_request request, ...)
{
    va_list ap;
    va_start(ap, request);
    pid_t pid = va_arg(ap, pid_t);
    void *addr = va_arg(ap, void *);
    void *data = va_arg(ap, void *);
    va_end(ap);

    if ((request != PTRACE_GETREGSET && request != PTRACE_SETREGSET) ||
        (uintptr_t)addr != NT_X86_XSTATE || data == NULL)
        return get_real()((int)request, pid, addr, data);

    struct iovec *user = data;
    long rc;
    pthread_mutex_lock(&lock);
    if (host_size == 0 && probe(pid) != 0) {
        pthread_mutex_unlock(&lock);
        return get_real()((int)request, pid, addr, data);
    }
    if (user->iov_len >= host_size) {
        pthread_mutex_unlock(&lock);
        return get_real()((int)request, pid, addr, data);
    }
    unsigned char *full = state_for(user->iov_base);
    unsigned char *tmp = NULL;
    if (!full) {
        full = tmp = malloc(host_size);
        if (!full) {
            pthread_mutex_unlock(&lock);
            errno = ENOMEM;
            return -1;
        }
    }
    struct iovec iov = {full, host_size};
    if (request == PTRACE_GETREGSET) {
        rc = get_real()(PTRACE_GETREGSET, pid, (void *)NT_X86_XSTATE, &iov);
        if (rc == 0) {
            size_t n = iov.iov_len < user->iov_len ? iov.iov_len : user->iov_len;
            memcpy(user->iov_base, full, n);
            user->iov_len = n;
        }
    } else {
        int fresh = tmp != NULL;
        /* A buffer never read through us (e.g. copied at fork): start from the live state. */
        if (!fresh) {
            int never_read = 1;
            for (size_t i = 0; i < host_size; i++)
                if (full[i]) {
                    never_read = 0;
                    break;
                }
            fresh = never_read;
        }
        if (fresh) {
            rc = get_real()(PTRACE_GETREGSET, pid, (void *)NT_X86_XSTATE, &iov);
            if (rc != 0)
                goto out;
            iov.iov_len = host_size;
        }
        memcpy(full, user->iov_base, user->iov_len);
        rc = get_real()(PTRACE_SETREGSET, pid, (void *)NT_X86_XSTATE, &iov);
    }
out:
    free(tmp);
    pthread_mutex_unlock(&lock);
    return rc;
}
