"""A steady-state Kalman filter on a modal reduced-order model of the flexible pendulum.

The tip deflection of the second link is not measured; the joint angle at O
is, with noise (1e-4 rad).  The script

1. linearizes the flexible double pendulum (n_p = 20 elements per link, light
   structural and joint damping: beta = 1e-3 s, c_joint = 100 N m s) about its
   hanging equilibrium with RCS and builds a modal ROM of the 30 lowest modes
   (58 states instead of 244), discretised with a zero-order hold at 10 ms;
2. designs the steady-state (discrete) Kalman gain for a random torque at O
   (process noise, 200 N m per sample) and the angle noise (python-control
   ``dlqe``);
3. runs the filter on measurements of the *full* linear model (MCS, 244
   states), which has been swinging for 3 s when the filter starts from zero,
   and compares the estimated tip deflection with the true one.

Why 30 modes: a white torque excites many modes, and the angle measurement
sees them.  Measured with this script's setup: with 4, 10, 16 and 30 modes the
late estimation error is 1.1, 0.8, 0.5 and 0.07 times the deflection's RMS —
whatever the ROM leaves out of the measured angle, the filter misattributes.

Saves a plot.  Run: python examples/kalman_flexible_pendulum.py [--out DIR]
"""

import argparse
import pathlib

import control as ct
import numpy as np

import linexport as lx
from linexport.models import flexible_pendulum

DT, T_END, T_BEFORE = 0.01, 30.0, 3.0
TORQUE_STD, ANGLE_STD = 200.0, 1e-4  # N m per sample, rad
MODES = 30


def build(n_p=20):
    mech = flexible_pendulum.build(n_p=n_p, beta=1e-3, c_joint=100.0)
    op = lx.static_equilibrium(mech)
    outputs = ["th1", "tip_deflection"]
    rom = lx.linearize(mech, op, "rcs", eigs=None).modal_statespace(MODES, outputs, dt=DT,
                                                                     static_correction=False)
    truth = lx.linearize(mech, op, "mcs", eigs=None).to_statespace(outputs=outputs, dt=DT)
    return rom, truth


def run(rom, truth, seed=0):
    rng = np.random.default_rng(seed)
    C_meas = rom.C[[0]]  # the filter sees th1 only
    # process noise enters through B (the torque); G = B s so that G QN G^T is exactly symmetric
    L, P, _ = ct.dlqe(rom.A, rom.B * TORQUE_STD, C_meas, np.eye(1), np.array([[ANGLE_STD**2]]))
    x_true = np.zeros(truth.nstates)
    for _ in range(int(T_BEFORE / DT)):  # the pendulum is already moving when the filter starts
        x_true = truth.A @ x_true + truth.B[:, 0] * TORQUE_STD * rng.standard_normal()
    x_hat = np.zeros(rom.nstates)
    t, true_tip, est_tip = [], [], []
    for k in range(int(T_END / DT)):
        y_true = truth.C @ x_true
        z = y_true[0] + ANGLE_STD * rng.standard_normal()
        t.append(k * DT)
        true_tip.append(y_true[1])
        est_tip.append(rom.C[1] @ x_hat)
        # the stationary filter of dlqe: x[k+1] = A x[k] + L (z[k] - C x[k]); the torque is unknown noise
        x_hat = rom.A @ x_hat + L[:, 0] * (z - (C_meas @ x_hat)[0])
        x_true = truth.A @ x_true + truth.B[:, 0] * TORQUE_STD * rng.standard_normal()
    predicted = float(np.sqrt(rom.C[1] @ P @ rom.C[1]))
    return np.array(t), np.array(true_tip), np.array(est_tip), predicted


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".")
    args = ap.parse_args(argv)
    rom, truth = build()
    t, true_tip, est_tip, predicted = run(rom, truth)
    err = est_tip - true_tip
    early = float(np.sqrt(np.mean(err[t < 1.0] ** 2)))
    late = float(np.sqrt(np.mean(err[t > T_END / 2] ** 2)))
    rms = float(np.sqrt(np.mean(true_tip[t > T_END / 2] ** 2)))
    print(f"modal ROM: {rom.nstates} states, full model {truth.nstates}")
    print(f"tip deflection RMS {1e3 * rms:.2f} mm; estimation error RMS {1e3 * early:.2f} mm in the first second, "
          f"{1e3 * late:.2f} mm in the second half (the filter's own prediction: {1e3 * predicted:.2f} mm)")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6))
    ax1.plot(t, 1e3 * true_tip, lw=1, label=f"true (full model, {truth.nstates} states)")
    ax1.plot(t, 1e3 * est_tip, "--", lw=1, label=f"Kalman estimate (modal ROM, {rom.nstates} states)")
    ax1.set_ylabel("tip deflection [mm]")
    ax1.set_xlabel("t [s] (first 10 s)")
    ax1.set_xlim(0, 10)
    ax1.legend(loc="upper right")
    ax1.set_title("flexible double pendulum: tip deflection from a noisy joint angle")
    window = int(0.5 / DT)
    rolling = np.sqrt(np.convolve(err**2, np.ones(window) / window, mode="same"))
    ax2.semilogy(t, 1e3 * rolling, label="estimation error (0.5 s RMS)")
    ax2.axhline(1e3 * predicted, color="k", ls="--", lw=0.8, label="steady-state prediction")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("error [mm]")
    ax2.legend(loc="upper right")
    fig.tight_layout()
    out = pathlib.Path(args.out) / "kalman_flexible_pendulum.png"
    fig.savefig(out, dpi=120)
    print(f"saved {out}")
    return {"early": early, "late": late, "rms": rms, "predicted": predicted, "rom_states": rom.nstates,
            "full_states": truth.nstates}


if __name__ == "__main__":
    main()
