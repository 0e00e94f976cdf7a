/* What one core sustains from its caches for the CPU kernel's access pattern: 256-bit loads,
 * stores and read-modify-writes (load, FMA, store) streaming over arrays of 16 KiB to 400 KiB,
 * in ns per 32 bytes, and the clock from a chain of dependent adds (3 cycles each on Zen 3 and
 * Skylake). The L2 figures are the floor a pass over a chunk's state can reach
 * (docs/benchmarks-log.md, 2026-12-22, "where each stage stands against this machine's limits").
 *
 *   cc -O2 -mavx2 -mfma -o l2_rates scripts/profile/l2_rates.c && ./l2_rates
 */
#include <immintrin.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void)
{
    struct timespec a;
    clock_gettime(CLOCK_MONOTONIC, &a);
    return a.tv_sec + 1e-9 * a.tv_nsec;
}

int main(void)
{
    double x = 1.0, y = 1.0000001, t0 = now();
    for (long i = 0; i < 300000000L; i++)
        __asm__ volatile("vaddsd %1,%0,%0" : "+x"(x) : "x"(y));
    double ghz = 3.0 * 300000000L / (now() - t0) / 1e9;
    printf("clock %.2f GHz (dependent adds, 3 cycles each) %g\n", ghz, x > 0 ? 0.0 : 1.0);
    size_t sizes[] = {16 << 10, 64 << 10, 128 << 10, 290 << 10, 400 << 10};
    for (int s = 0; s < 5; s++) {
        size_t n = sizes[s] / 4;
        float *v = aligned_alloc(64, n * 4);
        for (size_t i = 0; i < n; i++) v[i] = 1;
        long reps = (long)(4e9 / (n * 4));
        double blocks = (double)reps * n / 8;
        __m256 a = _mm256_set1_ps(0.999f), b = _mm256_set1_ps(0.001f);
        double t = now();
        for (long r = 0; r < reps; r++)
            for (size_t i = 0; i < n; i += 32)
                for (int k = 0; k < 32; k += 8)
                    _mm256_store_ps(v + i + k, _mm256_fmadd_ps(_mm256_load_ps(v + i + k), a, b));
        double rmw = (now() - t) / blocks * 1e9;
        __m256 c0 = _mm256_setzero_ps(), c1 = c0, c2 = c0, c3 = c0;
        t = now();
        for (long r = 0; r < reps; r++)
            for (size_t i = 0; i < n; i += 32) {
                c0 = _mm256_add_ps(c0, _mm256_load_ps(v + i));
                c1 = _mm256_add_ps(c1, _mm256_load_ps(v + i + 8));
                c2 = _mm256_add_ps(c2, _mm256_load_ps(v + i + 16));
                c3 = _mm256_add_ps(c3, _mm256_load_ps(v + i + 24));
            }
        double rd = (now() - t) / blocks * 1e9;
        t = now();
        for (long r = 0; r < reps; r++)
            for (size_t i = 0; i < n; i += 8) _mm256_store_ps(v + i, a);
        double wr = (now() - t) / blocks * 1e9;
        float o[8];
        _mm256_storeu_ps(o, _mm256_add_ps(_mm256_add_ps(c0, c1), _mm256_add_ps(c2, c3)));
        printf("%4zu KiB: ns per 32 B: read-modify-write %.3f, read %.3f, write %.3f (%g)\n",
               sizes[s] >> 10, rmw, rd, wr, o[0] > 0 ? 0.0 : 1.0);
        free(v);
    }
    return 0;
}
