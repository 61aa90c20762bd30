"""The paper's DPO objective (its equation in section 3.4; Rafailov et al. 2023), on log-probs.

The loss takes four tensors of summed sequence log-probabilities -- the policy's and the frozen
reference's, of the chosen and the rejected seams of each pair, all under the same condition --
and knows nothing of models; computing them is :func:`seamcrafter.model.sequence_logprobs`'s
job (the sum over a sequence's tokens of log pi(token | the tokens before, the point clouds),
PAD left out).

    loss = -log sigmoid(beta * [(log pi(S+) - log ref(S+)) - (log pi(S-) - log ref(S-))])

The implicit rewards, beta * (log pi(S) - log ref(S)), are what the training log reports.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class DPOLoss(nn.Module):
    """Direct Preference Optimization loss. ``beta`` scales the log-ratio margin (how far the
    policy may move from the reference before the loss stops pulling)."""

    def __init__(self, beta: float = 0.1):
        super().__init__()
        if not beta > 0:
            raise ValueError(f"beta must be positive, not {beta}")
        self.beta = float(beta)

    def forward(self, policy_chosen_logps: torch.Tensor, policy_rejected_logps: torch.Tensor,
                reference_chosen_logps: torch.Tensor, reference_rejected_logps: torch.Tensor):
        """Each (B,) summed log-probs. Returns (losses (B,), chosen_rewards (B,), rejected_rewards
        (B,)); the rewards are detached."""
        chosen_ratio = policy_chosen_logps - reference_chosen_logps
        rejected_ratio = policy_rejected_logps - reference_rejected_logps
        losses = -F.logsigmoid(self.beta * (chosen_ratio - rejected_ratio))
        return losses, self.beta * chosen_ratio.detach(), self.beta * rejected_ratio.detach()
