"""A damped-sinusoid fit written for the tests, independent of mastsway.measurements."""
import numpy as np


def sway_frequency_and_damping(t, x):
    """Damped frequency (Hz) and damping ratio of x(t), from a least-squares fit of
    A exp(-zeta w t) cos(w_d t + phi) + c done here (scipy's curve_fit), started from the
    zero-crossing period."""
    import scipy.optimize

    up = np.where((x[:-1] < 0) & (x[1:] >= 0))[0]
    f0 = 1.0 / np.mean(np.diff(t[up]))

    def decay(tt, a, f, zeta, phi, c):
        w = 2 * np.pi * f / np.sqrt(1 - zeta ** 2)
        return a * np.exp(-zeta * w * tt) * np.cos(2 * np.pi * f * tt + phi) + c

    p, _ = scipy.optimize.curve_fit(decay, t, x, p0=[x[0], f0, 0.02, 0.0, 0.0])
    return p[1], p[2]
