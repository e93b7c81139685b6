"""What the controller sees: the plant's state, delayed and noisy, pure numpy.

At control step k the controller reads

    q_m,k  = q_{k-d}  + w_q,k        w_q,k  ~ N(0, diag(sigma_q^2))     [rad]
    q'_m,k = q'_{k-d} + w_dq,k       w_dq,k ~ N(0, diag(sigma_dq^2))    [rad/s]

with d = delay_steps whole control periods and x_{k-d} = x_0 while k < d (the first
samples repeat the initial state). The noise comes from a numpy Generator seeded at every
`reset`, so a run is reproducible for a seed. The plant keeps the true state: the
constraint is judged on it, not on what the controller sees.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class Sensing:
    """A ring buffer of delay_steps + 1 states and Gaussian measurement noise."""

    def __init__(
        self,
        n: int,
        *,
        noise_q: float | Sequence[float] | np.ndarray = 0.0,
        noise_dq: float | Sequence[float] | np.ndarray = 0.0,
        delay_steps: int = 0,
        seed: int | None = 0,
    ) -> None:
        if not (isinstance(delay_steps, (int, np.integer)) and delay_steps >= 0):
            raise ValueError(f"sensing delay_steps must be a whole number >= 0, got {delay_steps!r}")
        std = []
        for name, value in (("q", noise_q), ("dq", noise_dq)):
            a = np.atleast_1d(np.asarray(value, dtype=float))
            if a.ndim != 1 or a.size not in (1, n) or not (np.all(np.isfinite(a)) and np.all(a >= 0)):
                raise ValueError(f"sensing noise {name} must be one value or {n} values, finite and >= 0, "
                                 f"got {a.tolist()}")
            std.append(np.broadcast_to(a, (n,)))
        self.n = n
        self.delay_steps = int(delay_steps)
        self.seed = seed
        self.std = np.concatenate(std)  # (sigma_q [rad], sigma_dq [rad/s]) per joint
        self._noisy = bool(np.any(self.std > 0))
        self._buffer = np.zeros((self.delay_steps + 1, 2 * n))  # rows: x_{k-d} .. x_k, cyclically
        self._noise = np.zeros(2 * n)
        self._k = 0
        self._rng = np.random.default_rng(seed)

    def reset(self, q0: np.ndarray, dq0: np.ndarray) -> None:
        """Fill the buffer with the initial state and re-seed the noise."""
        self._buffer[:, :self.n] = q0
        self._buffer[:, self.n:] = dq0
        self._k = 0
        self._rng = np.random.default_rng(self.seed)

    def measure(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Store the true (q_k, q'_k); return (q_m,k, q'_m,k), new arrays [rad], [rad/s]."""
        rows = self._buffer.shape[0]
        slot = self._buffer[self._k % rows]
        slot[:self.n] = q
        slot[self.n:] = dq
        self._k += 1
        y = self._buffer[self._k % rows]  # x_{k-d}: the oldest row (x_k itself when d = 0)
        if self._noisy:
            self._rng.standard_normal(out=self._noise)
            y = y + self.std * self._noise
        else:
            y = y.copy()
        return y[:self.n], y[self.n:]
