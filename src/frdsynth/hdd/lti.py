"""Exact simulation of long discrete LTI runs by block lifting: a few large matrix products.

For x[n+1] = A x[n] + B u[n], y[n] = C x[n] + D u[n], time is split into blocks of ``block`` samples.
The block-boundary states follow x_{b+1} = A^L x_b + [A^{L-1} B ... B] u_b (one matrix product for all
blocks' input terms, then a short recursion over the blocks); the outputs of all blocks are then
O x_b + T u_b with the observability matrix O and the block Toeplitz matrix T of Markov parameters.
"""

from __future__ import annotations

import numpy as np


def simulate_blocked(A, B, C, D, u, *, block: int = 64, x0=None) -> np.ndarray:
    """Simulate from ``x0`` (default zero) with input ``u`` of shape (N, m); returns y (N, p).

    Exact up to rounding (the same recursion, regrouped). ``block`` trades the recursion length
    N/block against the Toeplitz products' cost N*block*m*p.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    C = np.asarray(C, dtype=float).reshape(-1, A.shape[0])
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    D = np.asarray(D, dtype=float).reshape(p, m)
    u = np.asarray(u, dtype=float).reshape(-1, m)
    N = u.shape[0]
    L = max(1, min(int(block), N))
    nb = -(-N // L)
    U = np.zeros((nb * L, m))
    U[:N] = u
    U = U.reshape(nb, L * m)  # row b: u[bL], u[bL+1], ... (each m wide)

    # O[i] = C A^i, markov[i] = C A^(i-1) B (i >= 1), markov[0] = D; G[i] = A^(L-1-i) B
    O = np.empty((L, p, n))
    Ak = np.eye(n)
    for i in range(L):
        O[i] = C @ Ak
        Ak = A @ Ak
    AL = Ak
    G = np.empty((L, n, m))
    g = B.copy()
    for i in range(L - 1, -1, -1):
        G[i] = g
        g = A @ g
    markov = np.empty((L, p, m))
    markov[0] = D
    if L > 1:
        markov[1:] = O[: L - 1] @ B
    # Toeplitz: y[bL+i] += sum_{j<=i} markov[i-j] u[bL+j]
    T = np.zeros((L, p, L, m))
    for i in range(L):
        T[i, :, : i + 1, :] = np.moveaxis(markov[i::-1], 0, 1)
    T = T.reshape(L * p, L * m)

    drive = U @ G.transpose(0, 2, 1).reshape(L * m, n)  # (nb, n)
    X = np.empty((nb, n))
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
    ALt = AL.T
    for b in range(nb):
        X[b] = x
        x = x @ ALt + drive[b]
    Y = X @ O.transpose(2, 0, 1).reshape(n, L * p) + U @ T.T
    return Y.reshape(nb * L, p)[:N]


def simulate_reference(A, B, C, D, u, *, x0=None) -> np.ndarray:
    """The plain recursion, one step at a time (slow; for tests)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    C = np.asarray(C, dtype=float).reshape(-1, A.shape[0])
    D = np.asarray(D, dtype=float).reshape(C.shape[0], B.shape[1])
    u = np.asarray(u, dtype=float).reshape(-1, B.shape[1])
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    y = np.empty((u.shape[0], C.shape[0]))
    for k in range(u.shape[0]):
        y[k] = C @ x + D @ u[k]
        x = A @ x + B @ u[k]
    return y
