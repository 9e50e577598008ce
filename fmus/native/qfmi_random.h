/* qfmi_random.h: CPython's random.Random in C, bit for bit (the noise of the native Sensor).
 *
 * The generator is MT19937 (Matsumoto & Nishimura), seeded exactly as CPython's
 * random.Random(seed) seeds it from an int: init_genrand(19650218) followed by init_by_array
 * with the 32-bit words of |seed|, least significant first (one word 0 for seed 0).
 * qfmi_random_random() is random.Random.random(): genrand_res53, 53 random bits in [0, 1).
 * The state is plain data (it is saved and restored with the FMU state).
 */
#ifndef QFMI_RANDOM_H
#define QFMI_RANDOM_H

#include <stdint.h>

#define QFMI_MT_N 624

typedef struct {
    uint32_t mt[QFMI_MT_N];
    int32_t index;               /* next word of mt to temper; QFMI_MT_N: regenerate first */
} qfmi_random;

/* random.Random(seed) for an int seed (negative seeds as their absolute value, as CPython) */
void qfmi_random_seed(qfmi_random *rng, int64_t seed);
/* random.Random.random(): uniform on [0, 1), 53 bits */
double qfmi_random_random(qfmi_random *rng);
/* the next 32-bit output of MT19937 (random.Random.getrandbits(32)) */
uint32_t qfmi_random_uint32(qfmi_random *rng);

#endif
