"""Linear recursions ``x_{k+1} = Phi x_k + u_k`` over a block of steps, vectorised.

The vehicle's exact discretisation (:mod:`.discretise`) and the track's shaping filter
(:mod:`.track`) both advance a small state this way, one step per communication step or grid
point; step by step, numpy pays mostly in call overhead. When the forcing of a whole block
is known in advance, :class:`BlockRecursion` computes the block in about ``2 sqrt(N)`` calls.
"""

from __future__ import annotations

import math

import numpy as np

#: most multiply-adds of one matrix product here: OpenBLAS, numpy's BLAS, runs a product of
#: 262144 or more on several threads, and on the team's loaded 2-core machine one such product
#: took 20 times as long as on one thread, its spinning threads slowing every small product
#: after it (measured)
_MAX_PRODUCT = 131072
#: longest block whose sub-blocks' start states follow one by one [-]
_NESTED = 1024
#: states of fewer numbers (the track's 2) are rearranged one number at a time: numpy copies
#: rows of 2 numbers one call a row (a track block's recursion took 16 % less time this way,
#: measured); rows of the vehicle's 16 numbers copy faster whole
_NARROW = 4


def _swap_blocks(a: np.ndarray, out: np.ndarray, add: bool = False) -> None:
    """``out[i, j] = a[j, i]`` (the first two axes of a 3-d ``a`` swapped), or ``+=`` with
    ``add``."""
    if a.shape[2] < _NARROW:
        for c in range(a.shape[2]):
            if add:
                out[:, :, c] += a[:, :, c].T
            else:
                out[:, :, c] = a[:, :, c].T
    elif add:
        out += a.swapaxes(0, 1)
    else:
        out[...] = a.swapaxes(0, 1)


def unthreaded_matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for a tall ``a``, in row chunks small enough for BLAS to stay on this thread."""
    rows = max(1, _MAX_PRODUCT // (a.shape[1] * b.shape[1]))
    if len(a) <= rows:
        return a @ b
    out = np.empty((len(a), b.shape[1]))
    for i in range(0, len(a), rows):
        np.matmul(a[i:i + rows], b, out=out[i:i + rows])
    return out


class BlockRecursion:
    """``x_{k+1} = Phi x_k + u_k`` over a block of N steps in about ``2 sqrt(N)`` numpy calls
    (``3 N^(1/3)`` for long blocks).

    A step of the exact discretisation is a few products of small matrices, which numpy pays
    mostly in call overhead. With the forcing ``u_k`` of a whole block known in advance (the
    track ahead, inputs held), the block is cut into ``nb`` sub-blocks of ``L ~ sqrt(N)`` steps:
    the responses from rest within every sub-block advance together, one ``(nb, n) @ (n, n)``
    product per step of a sub-block; the sub-blocks' start states then follow from
    ``s_{b+1} = Phi^L s_b + z_b`` in ``nb`` small products; and every state is
    ``x = Phi^(j+1) s_b + z_(b, j)``, one product with the stacked powers of Phi. A block longer
    than :data:`_NESTED` (the track's) takes sub-blocks of ``L ~ N^(1/3)`` steps and computes
    the start states as a block recursion of their own: about ``3 N^(1/3)`` calls. The result is
    the step-by-step recursion up to rounding (the same sums in another order): for a stable
    Phi the difference does not grow along the block; with an eigenvalue 1 (a random walk)
    it grows as the rounding of the step-by-step recursion itself does.

    Parameters
    ----------
    Phi
        State transition of one step, (n, n).
    """

    def __init__(self, Phi: np.ndarray):
        self.Phi = np.asarray(Phi, dtype=float)
        # sub-block length -> ([Phi^1.T, ..., Phi^L.T] side by side, Phi^L.T)
        self._powers: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # sub-block length -> the recursion of the sub-blocks' start states (long blocks)
        self._starts: dict[int, BlockRecursion] = {}

    def _lifted(self, length: int) -> tuple[np.ndarray, np.ndarray]:
        powers = self._powers.get(length)
        if powers is None:
            stack = [self.Phi.T]
            for _ in range(length - 1):
                stack.append(stack[-1] @ self.Phi.T)   # (Phi^(j+1)).T = Phi^j.T @ Phi.T
            powers = (np.hstack(stack), stack[-1])
            self._powers[length] = powers
        return powers

    def __call__(self, x0: np.ndarray, forcing: np.ndarray) -> np.ndarray:
        """States after each step, ``x_1 .. x_N`` as (N, n), from ``x_0`` and ``u_0 .. u_(N-1)``.

        Parameters
        ----------
        x0
            State at the start of the block, (n,).
        forcing
            ``u_k``, (N, n): everything added to ``Phi x_k`` in step k.
        """
        count, n = forcing.shape
        # L = ceil(sqrt(N)); a block of more than _NESTED steps takes sub-blocks of about
        # N^(1/3) steps, whose start states, a recursion with Phi^L of N/L steps, are
        # computed as a block too: about 3 N^(1/3) calls in all instead of 2 sqrt(N)
        nested = count > _NESTED
        length = (round(count ** (1 / 3)) if nested else math.isqrt(count - 1)) + 1
        blocks = -(-count // length)
        # z[j, b] is step j of sub-block b: the sub-blocks side by side, contiguous per step
        u = np.zeros((blocks * length, n))
        u[:count] = forcing
        z = np.empty((length, blocks, n))
        _swap_blocks(u.reshape(blocks, length, n), z)
        lifted, phi_l = self._lifted(length)
        phi_t = self.Phi.T
        # responses from rest within each sub-block, all sub-blocks at once
        for j in range(1, length):
            z[j] += z[j - 1] @ phi_t
        # start state of each sub-block: s_(b+1) = Phi^L s_b + z_(b, L-1)
        starts = np.empty((blocks, n))
        s = np.asarray(x0, dtype=float)
        last = z[-1]
        if nested:
            inner = self._starts.get(length)
            if inner is None:
                inner = self._starts[length] = BlockRecursion(phi_l.T)
            starts[0] = s
            starts[1:] = inner(s, last[:-1])
        else:
            for b in range(blocks):
                starts[b] = s
                s = s @ phi_l + last[b]
        x = unthreaded_matmul(starts, lifted).reshape(blocks, length, n)
        _swap_blocks(z, x, add=True)
        return x.reshape(-1, n)[:count]
