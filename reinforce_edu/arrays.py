"""numpy or torch: the array plumbing that the exact dynamic programmes share.

The exact solvers accept a policy as a numpy array or as a ``torch.Tensor``; with a tensor the result is a
differentiable tensor, so that autograd through the dynamic programme is the exact policy gradient.  This module
recognises a tensor *without importing torch* (``import reinforce_edu`` must stay torch-free) and turns the
MDP's constant arrays into the matching kind.  It imports nothing of the package.

Examples
--------
>>> import numpy as np
>>> is_tensor(np.zeros(2)), array_module(np.zeros(2)) is np
(False, True)
>>> constant(np, [1, 2], None).dtype
dtype('float64')
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["array_module", "as_numpy", "checked_policy", "constant", "is_tensor"]


def is_tensor(x: Any) -> bool:
    """True for a ``torch.Tensor``, recognised by its ``detach`` method (so that this module need not import torch).

    Examples
    --------
    >>> is_tensor([1.0]), is_tensor(np.ones(1))
    (False, False)
    """
    return hasattr(x, "detach")


def array_module(x: Any):
    """``numpy`` for an array (or anything that is not a tensor), ``torch`` for a tensor."""
    if is_tensor(x):
        import torch  # optional here: only a tensor policy needs torch, and `import reinforce_edu` must not load it

        return torch
    return np


def constant(xp, array: Any, like):
    """``array`` as a float64 numpy array (``xp`` numpy), or as a constant tensor of ``like``'s dtype and device.

    Examples
    --------
    >>> constant(np, np.eye(2), None)
    array([[1., 0.],
           [0., 1.]])
    """
    if xp is np:
        return np.asarray(array, dtype=np.float64)
    return xp.tensor(np.array(array), dtype=like.dtype, device=like.device)


def as_numpy(x: Any) -> np.ndarray:
    """An array or a tensor as a numpy array, detached from any autograd graph (a tensor is copied to the CPU).

    Examples
    --------
    >>> as_numpy([[0.5, 0.5]])
    array([[0.5, 0.5]])
    """
    return x.detach().cpu().numpy() if is_tensor(x) else np.asarray(x)


def checked_policy(mdp, policy: Any):
    """``mdp.check_policy(policy)``; a tensor is checked through a numpy copy and returned as it is (for autograd).

    Examples
    --------
    >>> import reinforce_edu as rl
    >>> checked_policy(rl.figure1_world().to_mdp(), rl.uniform_policy(rl.figure1_world())).shape
    (16, 4)
    """
    if is_tensor(policy):
        mdp.check_policy(as_numpy(policy))
        return policy
    return mdp.check_policy(policy)
