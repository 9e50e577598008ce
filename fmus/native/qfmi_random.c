/* qfmi_random.c: CPython's random.Random (Modules/_randommodule.c) in C; see qfmi_random.h.
 * The algorithm and its constants are those of the MT19937 reference implementation. */
#include "qfmi_random.h"

#define MT_M 397
#define MATRIX_A 0x9908b0dfU
#define UPPER_MASK 0x80000000U
#define LOWER_MASK 0x7fffffffU

static void init_genrand(qfmi_random *rng, uint32_t s)
{
    uint32_t *mt = rng->mt;
    int i;
    mt[0] = s;
    for (i = 1; i < QFMI_MT_N; i++)
        mt[i] = 1812433253U * (mt[i - 1] ^ (mt[i - 1] >> 30)) + (uint32_t)i;
    rng->index = QFMI_MT_N;
}

static void init_by_array(qfmi_random *rng, const uint32_t *key, int key_length)
{
    uint32_t *mt = rng->mt;
    int i = 1, j = 0, k;
    init_genrand(rng, 19650218U);
    for (k = QFMI_MT_N > key_length ? QFMI_MT_N : key_length; k; k--) {
        mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1664525U)) + key[j] + (uint32_t)j;
        i++;
        j++;
        if (i >= QFMI_MT_N) {
            mt[0] = mt[QFMI_MT_N - 1];
            i = 1;
        }
        if (j >= key_length)
            j = 0;
    }
    for (k = QFMI_MT_N - 1; k; k--) {
        mt[i] = (mt[i] ^ ((mt[i - 1] ^ (mt[i - 1] >> 30)) * 1566083941U)) - (uint32_t)i;
        i++;
        if (i >= QFMI_MT_N) {
            mt[0] = mt[QFMI_MT_N - 1];
            i = 1;
        }
    }
    mt[0] = 0x80000000U; /* MSB is 1, assuring a non-zero initial array */
}

void qfmi_random_seed(qfmi_random *rng, int64_t seed)
{
    /* |seed| as little-endian 32-bit words; CPython uses as many words as its bits need (one for 0) */
    uint64_t n = seed < 0 ? (uint64_t)0 - (uint64_t)seed : (uint64_t)seed;
    uint32_t key[2];
    key[0] = (uint32_t)(n & 0xffffffffU);
    key[1] = (uint32_t)(n >> 32);
    init_by_array(rng, key, key[1] != 0 ? 2 : 1);
}

uint32_t qfmi_random_uint32(qfmi_random *rng)
{
    static const uint32_t mag01[2] = {0x0U, MATRIX_A};
    uint32_t *mt = rng->mt;
    uint32_t y;
    if (rng->index >= QFMI_MT_N) {
        int kk;
        for (kk = 0; kk < QFMI_MT_N - MT_M; kk++) {
            y = (mt[kk] & UPPER_MASK) | (mt[kk + 1] & LOWER_MASK);
            mt[kk] = mt[kk + MT_M] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        for (; kk < QFMI_MT_N - 1; kk++) {
            y = (mt[kk] & UPPER_MASK) | (mt[kk + 1] & LOWER_MASK);
            mt[kk] = mt[kk + (MT_M - QFMI_MT_N)] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        y = (mt[QFMI_MT_N - 1] & UPPER_MASK) | (mt[0] & LOWER_MASK);
        mt[QFMI_MT_N - 1] = mt[MT_M - 1] ^ (y >> 1) ^ mag01[y & 0x1U];
        rng->index = 0;
    }
    y = mt[rng->index++];
    y ^= (y >> 11);
    y ^= (y << 7) & 0x9d2c5680U;
    y ^= (y << 15) & 0xefc60000U;
    y ^= (y >> 18);
    return y;
}

double qfmi_random_random(qfmi_random *rng)
{
    uint32_t a = qfmi_random_uint32(rng) >> 5, b = qfmi_random_uint32(rng) >> 6;
    return (a * 67108864.0 + b) * (1.0 / 9007199254740992.0);
}
