"""Reference solutions written with numpy and scipy only (no bgjax): an independent generator
of synthetic ride data for the identification experiments.

- `full_car_matrices`: `M, B, K` and the road matrices of the 7-DOF car, entry by entry from
  Newton–Euler (the same conventions as `bgjax.FullCar`: `q = [z, φ, θ, z_FL, z_FR, z_RL,
  z_RR]`, `x` forward, `y` to the right, `z` up, the body above corner `c` at
  `z + y_c φ − x_c θ`).
- `iso8608_tracks`: two independent tracks of an ISO 8608 road (waviness 2) as sums of
  cosines with random phases in ISO 8608's tabulated band, evaluated exactly at any distance.
- `iso8608_markov_track`: one ISO 8608 track (waviness 2) with its white slope unbounded
  above (flat below the lower band edge), sampled exactly at any set of distances.
- `simulate_full_car`: `scipy.signal.lsim` of the car's state space for road samples that are
  linearly interpolated in time (lsim's first-order hold), from a given initial state.

Not a script: its name starts with `_`, so the experiment tests' discovery skips it.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "FULL_CAR_CHANNELS",
    "REFERENCE_CAR",
    "full_car_matrices",
    "iso8608_markov_track",
    "iso8608_tracks",
    "simulate_full_car",
]

CORNERS = ("FL", "FR", "RL", "RR")
FULL_CAR_CHANNELS = ("heave_acceleration", "roll_acceleration", "pitch_acceleration") + tuple(
    f"suspension_deflection_{c}" for c in CORNERS
)
# The 7-DOF car the identification experiments generate data with (SI units).
REFERENCE_CAR = dict(
    m_s=1200.0, I_xx=420.0, I_yy=1800.0, m_u=[40.0, 41.0, 36.0, 35.0],
    k_s=[30000.0, 28000.0, 25000.0, 26000.0], b_s=[2200.0, 2000.0, 1900.0, 2100.0],
    k_t=200000.0, b_t=60.0, a=1.1, b=1.5, t_f=1.5, t_r=1.48,
)  # fmt: skip
# ISO 8608 class roughness G_d(n0) [m³] at n0 = 0.1 cycles/m (geometric class means).
ISO8608_ROUGHNESS = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6, "E": 4096e-6}


def _per_corner(value) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (4,)).copy()


def corner_positions(car: dict) -> tuple[np.ndarray, np.ndarray]:
    x = np.array([car["a"], car["a"], -car["b"], -car["b"]])
    y = 0.5 * np.array([-car["t_f"], car["t_f"], -car["t_r"], car["t_r"]])
    return x, y


def full_car_matrices(car: dict):
    """`(M, B, K, K_road, B_road)` with `M q̈ + B q̇ + K q = K_road z0 + B_road ż0`.

    The suspension force at corner c is `k_c (z_w − z_c) + b_c (ż_w − ż_c)` up on the body at
    `(x_c, y_c)`; the tyre force `k_t (z0 − z_w) + b_t (ż0 − ż_w)` up on the wheel."""
    x, y = corner_positions(car)

    def assemble(spring, tyre):
        k = np.zeros((7, 7))
        # Body rows: generalised forces of the corner springs through z_c = z + y φ − x θ.
        lever = np.stack([np.ones(4), y, -x])  # (3, 4): ∂z_c/∂(z, φ, θ)
        k[:3, :3] = (lever * spring) @ lever.T
        k[:3, 3:] = -lever * spring
        k[3:, :3] = k[:3, 3:].T
        k[3:, 3:] = np.diag(spring + tyre)
        road = np.zeros((7, 4))
        road[3:, :] = np.diag(tyre)
        return k, road

    stiffness, road_stiffness = assemble(_per_corner(car["k_s"]), _per_corner(car["k_t"]))
    damping, road_damping = assemble(_per_corner(car["b_s"]), _per_corner(car["b_t"]))
    mass = np.diag(np.concatenate([[car["m_s"], car["I_xx"], car["I_yy"]],
                                   _per_corner(car["m_u"])]))  # fmt: skip
    return mass, damping, stiffness, road_stiffness, road_damping


def iso8608_tracks(rng: np.random.Generator, road_class: str, *, n_tracks: int = 2,
                   min_frequency: float = 0.011, max_frequency: float = 2.83,
                   n_components: int = 3000):  # fmt: skip
    """`z(s)`: `n_tracks` independent ISO 8608 tracks (waviness 2) as functions of distance.

    Each track is `Σ_i sqrt(2 G_d(n_i) Δn) cos(2π n_i s + φ_i)` over `n_components`
    log-spaced spatial frequencies in the band (a random phase each), whose variance is the
    integral of the PSD `G_d(n) = G_d(n0) (n / n0)^-2` over the band."""
    edges = np.geomspace(min_frequency, max_frequency, n_components + 1)
    n = np.sqrt(edges[:-1] * edges[1:])
    psd = ISO8608_ROUGHNESS[road_class] * (n / 0.1) ** -2.0
    amplitude = np.sqrt(2.0 * psd * np.diff(edges))
    phases = rng.uniform(0.0, 2 * np.pi, size=(n_tracks, n.size))

    def profile(s: np.ndarray, track: int) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        out = np.empty_like(s)
        for lo in range(0, s.size, 2048):  # bounded memory: 2048 × n_components at a time
            chunk = s[lo : lo + 2048]
            out[lo : lo + 2048] = np.cos(2 * np.pi * chunk[:, None] * n[None, :]
                                         + phases[track][None, :]) @ amplitude  # fmt: skip
        return out

    return profile


def iso8608_markov_track(rng: np.random.Generator, road_class: str, distances, *,
                         min_frequency: float = 0.011) -> np.ndarray:  # fmt: skip
    """Heights [m] of one ISO 8608 track (waviness 2) at `distances` [m] (any order, repeats
    allowed), exactly.

    With waviness 2 the slope is white: `G_d(n) = G_d(n0) n0² / n²`, here flattened below
    `n_lo = min_frequency`, `G_d(n) = G_d(n0) n0² / (n² + n_lo²)`: the height is then an
    Ornstein–Uhlenbeck process in distance, `dz/ds = −α z + σ ξ` (`α = 2π n_lo`,
    `σ² = 2π² n0² G_d(n0)`, `ξ` of unit two-sided PSD), whose one-sided PSD is
    `2σ²/(α² + 4π² n²)`, the expression above. Its values at sorted points follow the
    exact autoregression `z_{i+1} = e^{−α Δ_i} z_i + N(0, σ²/(2α) (1 − e^{−2α Δ_i}))` from a
    stationary start; no band-limited synthesis, so the road is as rough at short waves as
    ISO 8608's slope says (a real road, before the tyre's contact patch smooths it)."""
    s = np.asarray(distances, dtype=float)
    order = np.argsort(s, kind="stable")
    sorted_s = s[order]
    alpha = 2.0 * np.pi * min_frequency
    variance = 2.0 * np.pi**2 * 0.1**2 * ISO8608_ROUGHNESS[road_class] / (2.0 * alpha)
    decay = np.exp(-alpha * np.diff(sorted_s))
    steps = np.sqrt(variance * (1.0 - decay**2)) * rng.normal(size=decay.size)
    z = np.empty(s.size)
    z[0] = np.sqrt(variance) * rng.normal()
    for i in range(decay.size):  # a recursion over points: the generator's only loop
        z[i + 1] = decay[i] * z[i] + steps[i]
    out = np.empty(s.size)
    out[order] = z
    return out


def full_car_state_space(car: dict):
    """`(A, B_z, B_v, C)` of `ẋ = A x + B_z z0 + B_v ż0`, `x = [q, q̇]`, and the output rows
    `C` of `FULL_CAR_CHANNELS` (none of them feeds the road through directly)."""
    mass, damping, stiffness, road_k, road_b = full_car_matrices(car)
    m_inv = np.linalg.inv(mass)
    a = np.block([[np.zeros((7, 7)), np.eye(7)], [-m_inv @ stiffness, -m_inv @ damping]])
    b_z = np.vstack([np.zeros((7, 4)), m_inv @ road_k])
    b_v = np.vstack([np.zeros((7, 4)), m_inv @ road_b])
    x, y = corner_positions(car)
    # Body accelerations: the body rows of q̈ (the road acts on the wheels only).
    c_acc = a[7:10]
    # Deflections: z_w,c − (z + y_c φ − x_c θ).
    c_def = np.zeros((4, 14))
    for i in range(4):
        c_def[i, 0], c_def[i, 1], c_def[i, 2], c_def[i, 3 + i] = -1.0, -y[i], x[i], 1.0
    return a, b_z, b_v, np.vstack([c_acc, c_def])


def simulate_full_car(car: dict, ts: np.ndarray, road: np.ndarray, x0: np.ndarray):
    """The `FULL_CAR_CHANNELS` over road heights `road` `(n_times, 4)` sampled at `ts`,
    linearly interpolated in between, from the state `x0` at `ts[0]`, by `scipy.signal.lsim`.

    The road rate enters through `x̃ = x − B_v z0`, for which `ẋ̃ = A x̃ + (B_z + A B_v) z0`
    is driven by `z0` alone: lsim's linear interpolation of `z0` is then the exact input."""
    import scipy.signal

    a, b_z, b_v, c = full_car_state_space(car)
    system = scipy.signal.StateSpace(a, b_z + a @ b_v, c, c @ b_v)
    _, y, _ = scipy.signal.lsim(system, road, ts, X0=np.asarray(x0) - b_v @ road[0])
    return y
