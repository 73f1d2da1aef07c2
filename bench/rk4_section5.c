/* Reference C RK4 of the Section 5 system (Eq. 22-25), the baseline that
 * bench_kernel.py compiles and times beside the numba kernel.  Same parameters,
 * step and duration as the Python side; prints the final speed and ns/step. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static const double m = 10.0, J = 0.02, c = 60.0, ke = 80000.0, kz = 160000.0;
static const double km = 0.5, R = 5.0, L = 0.01;

static void rhs(const double *s, double V, double *ds) {
    double x = s[0], y = s[1], xd = s[2], yd = s[3], th = s[4], thd = s[5], i = s[6];
    double cs = cos(th), sn = sin(th);
    double eta = x * cs + y * sn, zeta = -x * sn + y * cs;
    double fe = -ke * eta, fz = -kz * zeta;
    double fx = fe * cs - fz * sn, fy = fe * sn + fz * cs;
    double load = -(fe * zeta - fz * eta);
    ds[0] = xd; ds[1] = yd;
    ds[2] = (fx - c * xd) / m; ds[3] = (fy - c * yd) / m;
    ds[4] = thd; ds[5] = (km * i - load) / J;
    ds[6] = (V - km * thd - R * i) / L;
}

int main(int argc, char **argv) {
    double V = argc > 1 ? atof(argv[1]) : 60.0;
    double T = argc > 2 ? atof(argv[2]) : 100.0;
    double dt = 1e-4;
    long n = (long)(T / dt + 0.5);
    double s[7] = {0, 0, 0.1, 0, 0, 0, 0}, k1[7], k2[7], k3[7], k4[7], tmp[7];
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long step = 0; step < n; ++step) {
        rhs(s, V, k1);
        for (int q = 0; q < 7; ++q) tmp[q] = s[q] + 0.5 * dt * k1[q];
        rhs(tmp, V, k2);
        for (int q = 0; q < 7; ++q) tmp[q] = s[q] + 0.5 * dt * k2[q];
        rhs(tmp, V, k3);
        for (int q = 0; q < 7; ++q) tmp[q] = s[q] + dt * k3[q];
        rhs(tmp, V, k4);
        for (int q = 0; q < 7; ++q) s[q] += dt / 6.0 * (k1[q] + 2 * k2[q] + 2 * k3[q] + k4[q]);
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    double ns = ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / n;
    printf("%.9f %.3f\n", s[5], ns);
    return 0;
}
