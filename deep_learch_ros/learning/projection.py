"""
The projection step's parts: its masked regression loss, its penalty terms, its arithmetic.

The projection (:meth:`.trainer.LearchTrainer.project`) fits the network to the
functional gradient's targets by Adam steps on the masked squared error, with the
proximal and weight-decay terms added to the gradients (:func:`add_penalty_gradients`)
and, at ``precision`` bfloat16, the passes under autocast (:func:`projection_autocast`).
"""

import torch


#: What the CLI and the learner say when bfloat16 is asked for where it is emulated.
EMULATED_BFLOAT16 = ('this CPU has no bfloat16 arithmetic (AVX-512 BF16 or AMX): precision '
                     'bfloat16 is emulated, several times slower a projection step than '
                     'float32 (docs/speed.md)')


def bfloat16_is_emulated(device: torch.device) -> bool:
    """Tell whether bfloat16 on ``device`` is a CPU's emulation (no AVX-512 BF16, no AMX)."""
    if torch.device(device).type != 'cpu':
        return False
    try:
        return not (torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())
    except AttributeError:          # a torch that cannot tell: say nothing
        return False


def projection_autocast(device: torch.device, precision: str):
    """Return the autocast context of the projection's step at ``precision`` on ``device``."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == 'bfloat16')


def masked_regression_loss(net, x: torch.Tensor, y: torch.Tensor, m: torch.Tensor,
                           log_space: bool = True, sparsity: float = 0.0) -> torch.Tensor:
    """
    Return ``1/2 mean over m of (log c - y)^2`` for inputs x [B, C, H, W].

    y [B, H, W] are log-cost targets (costs when not ``log_space``), m [B, H, W]
    the cells that have one. The mean is a masked sum over a fixed-size tensor
    (not ``[m]`` indexing, whose size changes batch to batch), so a compiled
    graph is reused. Plus ``sparsity`` times the mean over every cell of the
    network's sparse term (:meth:`.networks.CostNetwork.body_terms`), if it has one.
    """
    pred, term = net.outputs(x, log_space)
    err = torch.where(m, pred - y, 0.0)
    loss = 0.5 * (err ** 2).sum() / m.sum()
    if sparsity and term is not None:
        loss = loss + sparsity * term.mean()
    return loss


def add_penalty_gradients(params: list, anchor: list, proximal: float,
                          weight_decay: float) -> None:
    """
    Add the gradients of ``proximal/2 |w - w_t|^2 + weight_decay/2 |w|^2`` to ``params``.

    ``proximal (w - w_t) + weight_decay w``, one fused update over all tensors
    (the same step as putting the two terms in the loss, without the autograd
    graph of a sum over every parameter tensor).
    """
    used = [(p, a) for p, a in zip(params, anchor) if p.grad is not None]
    if not used:
        return
    grads = [p.grad for p, _ in used]
    weights = [p for p, _ in used]
    with torch.no_grad():
        if proximal:
            torch._foreach_add_(grads, torch._foreach_sub(weights, [a for _, a in used]),
                                alpha=proximal)
        if weight_decay:
            torch._foreach_add_(grads, weights, alpha=weight_decay)
