/* What the two guards (fmu_src/fmi2_guard.c, fmu_src/fmi3_guard.c) share, type-free: the table
   of the handles they hand out, the path of the binary each one fronts, an attribute of the
   FMU's modelDescription.xml, and the UTF-8 checks.
   Nothing here knows FMI's types or any defect of pythonfmu or pythonfmu3 (those stay in each
   guard, so that either guard can be changed or dropped on its own); each guard includes this
   file once, after defining GUARD_HANDLE_BASE (the first handle it hands out: the two guards'
   handles differ, so that one's handle is never taken for the other's). Every function is
   static: each guard's library has its own copy and its own table. */
#ifndef WCR_GUARD_COMMON_H
#define WCR_GUARD_COMMON_H

#include <dlfcn.h>
#include <limits.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef GUARD_HANDLE_BASE
#error "define GUARD_HANDLE_BASE before including guard_common.h"
#endif

/* --- the binary behind the guard ------------------------------------------------------------ */

/* The path of <this library's name>_pythonfmu.so in this library's own folder, where the build
   put the binary the guard fronts; 0 with a message in `why` if it cannot be named. */
static int inner_binary_path(char *path, size_t path_size, char *why, size_t why_size) {
    Dl_info info;
    if (!dladdr((void *)&inner_binary_path, &info) || !info.dli_fname) {
        snprintf(why, why_size, "cannot find the FMU's own binary (dladdr failed)");
        return 0;
    }
    char self[PATH_MAX];
    if (!realpath(info.dli_fname, self)) snprintf(self, sizeof self, "%s", info.dli_fname);
    size_t n = strlen(self);
    if (n < 3 || strcmp(self + n - 3, ".so") != 0) {
        snprintf(why, why_size, "the FMU's binary %s does not end in .so", self);
        return 0;
    }
    if ((size_t)snprintf(path, path_size, "%.*s_pythonfmu.so", (int)(n - 3), self) >= path_size) {
        snprintf(why, why_size, "the path of the FMU's binary %s is too long", self);
        return 0;
    }
    return 1;
}

/* --- the FMU's model description ------------------------------------------------------------- */

/* The value of the root element's attribute `name` (guid, instantiationToken) in the
   modelDescription.xml of the unpacked FMU whose resources folder is `resources` (the file beside
   that folder, within its first 64 KB), in `value`; 0 if the file cannot be read or names none. */
static int model_attribute(const char *resources, const char *name, char *value, size_t size) {
    char file[PATH_MAX + 32], key[64];
    if ((size_t)snprintf(key, sizeof key, "%s=\"", name) >= sizeof key) return 0;
    size_t n = strlen(resources), key_size = strlen(key);
    while (n > 1 && resources[n - 1] == '/') n--;
    const char *end = resources + n;
    while (end > resources && end[-1] != '/') end--;        /* the parent of resources/ */
    snprintf(file, sizeof file, "%.*smodelDescription.xml", (int)(end - resources), resources);
    FILE *f = fopen(file, "rb");
    if (!f) return 0;
    static const size_t head_size = 65536;
    char *head = malloc(head_size + 1);
    size_t got = head ? fread(head, 1, head_size, f) : 0;
    fclose(f);
    if (!head) return 0;
    head[got] = 0;
    int found = 0;
    for (char *p = strstr(head, key); p && !found; p = strstr(p + 1, key)) {
        if (p > head && (p[-1] == ' ' || p[-1] == '\n' || p[-1] == '\t' || p[-1] == '\r')) {
            char *start = p + key_size, *close = strchr(start, '"');
            if (close && (size_t)(close - start) < size) {
                snprintf(value, size, "%.*s", (int)(close - start), start);
                found = 1;
            }
        }
    }
    free(head);
    return found;
}

/* --- handles -------------------------------------------------------------------------------- */

/* The handles handed out and still live (instances and states): a number -> object table,
   open addressing. A handle is a new number each time, so that a master's stale or made-up
   handle is found in no entry and nothing is read through it, and one that no other copy of
   this library in the process hands out either: a master that unpacks an FMU for each run loads
   a copy per run, each with its own table, and a handle of one copy passed to another must be
   found in none of its entries (it named that copy's own instance or state before). So the high
   bits of a handle are this copy's (the page of its own next_count, distinct for distinct copies;
   none on 32 bits, where there is no room), the low HANDLE_LOW_BITS count by 16 from
   GUARD_HANDLE_BASE's, re-used only after 2^24 handles. */
typedef struct { uintptr_t handle; void *object; } live_entry;
static live_entry *live = NULL;
static size_t live_capacity = 0, live_used = 0;   /* used: entries and tombstones */
#define HANDLE_LOW_BITS 28
#define HANDLE_LOW_MASK (((uintptr_t)1 << HANDLE_LOW_BITS) - 1)
static uintptr_t next_count = GUARD_HANDLE_BASE & HANDLE_LOW_MASK;
#define TOMBSTONE ((uintptr_t)1)

static uintptr_t copy_tag(void) {
#if UINTPTR_MAX > 0xffffffffu
    return ((uintptr_t)&next_count >> 12) << HANDLE_LOW_BITS;     /* user addresses < 2^47 */
#else
    return 0;
#endif
}

static size_t slot_of(uintptr_t h, size_t capacity) {
    uint64_t x = h;
    x ^= x >> 33; x *= 0xff51afd7ed558ccdULL; x ^= x >> 33;
    return (size_t)x & (capacity - 1);
}

static void *live_find(const void *p) {       /* with `lock` held */
    uintptr_t h = (uintptr_t)p;
    if (h <= TOMBSTONE || !live) return NULL;
    for (size_t i = slot_of(h, live_capacity);; i = (i + 1) & (live_capacity - 1)) {
        if (live[i].handle == h) return live[i].object;
        if (!live[i].handle) return NULL;
    }
}

/* A new handle for `object`, entered in the table; 0 if out of memory. With `lock` held. */
static uintptr_t live_add(void *object) {
    if ((live_used + 1) * 2 > live_capacity) {
        /* sized for the live entries, not the tombstones: handles added and removed (each state
           the master gets and frees) must not grow it for good */
        size_t entries = 0, capacity = 64;
        for (size_t i = 0; i < live_capacity; i++) entries += live[i].handle > TOMBSTONE;
        while ((entries + 1) * 4 > capacity) capacity *= 2;
        live_entry *table = calloc(capacity, sizeof *table);
        if (!table) return 0;
        size_t used = 0;
        for (size_t i = 0; i < live_capacity; i++) {
            if (live[i].handle > TOMBSTONE) {
                size_t j = slot_of(live[i].handle, capacity);
                while (table[j].handle) j = (j + 1) & (capacity - 1);
                table[j] = live[i];
                used++;
            }
        }
        free(live);
        live = table;
        live_capacity = capacity;
        live_used = used;
    }
    next_count = (next_count + 16) & HANDLE_LOW_MASK;
    if (next_count <= TOMBSTONE) next_count = 16;                    /* after 2^24 handles */
    uintptr_t h = copy_tag() | next_count;
    size_t i = slot_of(h, live_capacity);
    while (live[i].handle > TOMBSTONE) i = (i + 1) & (live_capacity - 1);
    if (!live[i].handle) live_used++;
    live[i].handle = h;
    live[i].object = object;
    return h;
}

static void live_remove(uintptr_t h) {        /* with `lock` held */
    if (h <= TOMBSTONE || !live) return;
    for (size_t i = slot_of(h, live_capacity);; i = (i + 1) & (live_capacity - 1)) {
        if (live[i].handle == h) { live[i].handle = TOMBSTONE; live[i].object = NULL; return; }
        if (!live[i].handle) return;
    }
}

/* --- text ----------------------------------------------------------------------------------- */

/* Offset of the first byte that breaks UTF-8 (overlong forms, surrogates and code points
   beyond U+10FFFF included), or -1 if `s` is valid. */
static long utf8_error(const char *text) {
    const unsigned char *s = (const unsigned char *)text, *p = s;
    while (*p) {
        unsigned c = *p;
        int n;
        unsigned cp;
        if (c < 0x80) { p++; continue; }
        else if ((c & 0xE0) == 0xC0) { n = 1; cp = c & 0x1F; }
        else if ((c & 0xF0) == 0xE0) { n = 2; cp = c & 0x0F; }
        else if ((c & 0xF8) == 0xF0) { n = 3; cp = c & 0x07; }
        else return (long)(p - s);
        for (int k = 1; k <= n; k++) {
            if ((p[k] & 0xC0) != 0x80) return (long)(p - s);
            cp = (cp << 6) | (p[k] & 0x3F);
        }
        if ((n == 1 && cp < 0x80) || (n == 2 && cp < 0x800) || (n == 3 && cp < 0x10000) ||
            cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
            return (long)(p - s);
        p += n + 1;
    }
    return -1;
}

/* `text` with every byte that breaks UTF-8 written as \xNN (malloc'd; NULL if out of memory). */
static char *sanitized(const char *text) {
    size_t n = strlen(text);
    char *out = malloc(4 * n + 1), *q = out;
    if (!out) return NULL;
    const char *p = text;
    while (*p) {
        long bad = utf8_error(p);
        size_t good = bad < 0 ? strlen(p) : (size_t)bad;
        memcpy(q, p, good);
        q += good;
        p += good;
        if (bad >= 0) {
            q += sprintf(q, "\\x%02x", (unsigned char)*p);
            p++;
        }
    }
    *q = 0;
    return out;
}

#endif
