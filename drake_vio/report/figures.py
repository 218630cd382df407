"""Figures (matplotlib, headless Agg backend), each with units and legend."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

_AXES = ("x", "y", "z")


def sensors_figure(data, config, filename):
    """IMU readings against truth and stereo errors against range.

    Args:
        data: name → (times, values) as logged by the sensors demo.
        config: the demo's config (stereo parameters for the model line).
    """
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    for ax, port, unit in ((axes[0, 0], "gyro", "rad/s"),
                           (axes[0, 1], "accel", "m/s²")):
        t, y = data[port]
        t_true, y_true = data[port + "_truth"]
        for i, name in enumerate(_AXES):
            line, = ax.plot(t, y[:, i], lw=0.6, label=f"{name} measured")
            ax.plot(t_true, y_true[:, i], "--", color=line.get_color(),
                    lw=1.0, label=f"{name} true")
        ax.set_title(f"IMU {port} (IMU frame)")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{port} [{unit}]")
        ax.legend(ncol=3, fontsize="small")

    t, valid = data["landmark_valid"]
    n = valid.shape[1]
    y = data["landmarks"][1].reshape(-1, n, 3)
    y_true = data["landmarks_truth"][1].reshape(-1, n, 3)
    ok = (valid > 0.5) & (data["landmark_valid_truth"][1] > 0.5)
    error = np.linalg.norm(y - y_true, axis=2)
    ax = axes[1, 0]
    for i in range(n):
        ax.plot(t[ok[:, i]], 1e3 * error[ok[:, i], i], ".", ms=2,
                label=f"landmark {i}")
    ax.set_title("stereo measurement error ‖y_i − R_WSᵀ(p_i − p_WS)‖")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("error [mm]")
    ax.legend(ncol=3, fontsize="small", markerscale=4)

    ax = axes[1, 1]
    rng = np.linalg.norm(y_true, axis=2)
    ax.plot(rng[ok], 1e3 * error[ok], ".", ms=2, alpha=0.4,
            label="measured")
    z = np.linspace(max(rng[ok].min(), 0.1), rng[ok].max(), 50)
    stereo = config.stereo
    sigma_z = z**2 * stereo.disparity_noise_px / (
        stereo.focal_px * stereo.baseline_m)
    ax.plot(z, 1e3 * sigma_z, "k-", label="σ_z = z² σ_d / (f b)")
    ax.plot(z, 3e3 * sigma_z, "k:", label="3 σ_z")
    ax.set_title("stereo error against range")
    ax.set_xlabel("range from the IMU [m]")
    ax.set_ylabel("error [mm]")
    ax.legend(fontsize="small", markerscale=4)
    fig.tight_layout()
    fig.savefig(filename, dpi=110)
    plt.close(fig)
